"""Layers shared by the models: attention points, heatmaps, the softmax transformation, hierarchical LSTM."""

from train.layers.hierarchical_lstm import FlatLSTM, HierarchicalLSTM
from train.layers.softmax_transform import SoftmaxTransform
from train.layers.spatial_softmax import InverseSpatialSoftmax, SpatialSoftmax

__all__ = ["FlatLSTM", "HierarchicalLSTM", "InverseSpatialSoftmax", "SoftmaxTransform", "SpatialSoftmax"]
