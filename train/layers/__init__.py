"""Layers shared by the models: attention points, heatmaps, the softmax transformation, hierarchical LSTM,
a stride-1 transposed convolution run as a convolution, and channels-last memory for convolutions."""

from train.layers.channels_last import channels_last
from train.layers.conv_transpose import ConvTranspose2dAsConv
from train.layers.hierarchical_lstm import FlatLSTM, HierarchicalLSTM
from train.layers.softmax_transform import SoftmaxTransform
from train.layers.spatial_softmax import InverseSpatialSoftmax, SpatialSoftmax

__all__ = ["ConvTranspose2dAsConv", "FlatLSTM", "HierarchicalLSTM", "InverseSpatialSoftmax", "SoftmaxTransform",
           "SpatialSoftmax", "channels_last"]
