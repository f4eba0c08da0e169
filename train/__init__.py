"""train: QDM-RNN, Stochastic SARNN, handover LSTM-RNN, ProMP baseline; training and evaluation."""
