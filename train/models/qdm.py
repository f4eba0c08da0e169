"""QDM-RNN (paper 000): attention points from a CNN, hierarchical LSTM, softmax-transformed multi-step poses.

Every T-th frame goes in (image i_t and pose a_t = (y, z, gripper)); out come the
poses at t+1..t+T, each dimension a distribution over N bins, and the attention
points at t+T. Training is full-sequence BPTT with teacher forcing: the encoder
CNN runs over all frames of a batch in one call (its main cost), then the LSTM
steps through the sequence. Loss (paper 000, eq. 1): 0.1 * MSE(points decoded at
t+T, points encoded at t+T) + 1.0 * cross-entropy(poses t+1..t+T).

Opt-in and not the paper's: `image_weight > 0` adds a spatial autoencoder's
reconstruction (Finn et al. 2016, "Deep spatial autoencoders"): each frame's
points are decoded to the frame, grey and at half size, so that the points must
say where things are. Without it the encoder here settles on points that do not
move with the cups (docs/results/qdm/REPORT.md). `image_decoder="heatmap"` (the
default) draws a Gaussian heatmap at each point and convolves it into the frame,
with a learned background: convolutions draw the same cup wherever its point
is, so a point on the cups is the cheapest way to draw them, and it lands
between A and C at B, which was never trained. `"linear"` (Finn et al.'s one
linear layer) can tell three trained frames apart by points that sit anywhere,
and its points did not follow the cups (docs/results/qdm/attempt-2).

Opt-in and not the paper's: `input_ratio < 1` feeds each step's pose input as
that share of the true pose plus the rest of the model's own last prediction
(eipl's `input_param`, from the same lab's toolkit). A model fed only the true
pose can copy the pose history and never need its camera; one fed partly its
own predictions pays in training for a wrong first move.

Ablations (paper 000, Table I): `hierarchy=False` (one LSTM), `softmax=False`
(one regression output per value, MSE) and `horizon=1`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from train.layers import FlatLSTM, HierarchicalLSTM, InverseSpatialSoftmax, SoftmaxTransform, SpatialSoftmax
from train.layers.channels_last import channels_last
from train.layers.softmax_transform import DEFAULT_SIGMA_BINS

POSE_DIMS = 3  # paper 000: hand y, z in the arm's plane and the gripper
IMAGE_DECODERS = ("heatmap", "linear")
DECODES = ("mode", "mean", "fit")


@dataclass
class QDMConfig:
    """Hyper-parameters; the defaults are paper 000's (Sec. IV-C) unless noted."""

    camera: str = "head"
    points: int = 5  # attention points
    modality_hidden: int = 50  # LSTM_pt and LSTM_pose
    union_hidden: int = 20  # LSTM_union
    bins: int = 2000  # N per pose dimension
    sigma_bins: float = DEFAULT_SIGMA_BINS  # softmax transformation width, in bins (see softmax_transform.py)
    horizon: int = 3  # T: inputs every T steps, poses t+1..t+T out
    hierarchy: bool = True
    softmax: bool = True
    point_weight: float = 0.1  # alpha_pt
    pose_weight: float = 1.0  # alpha_pose
    temperature: float = 0.01  # spatial softmax (ours: the paper gives none)
    pose_noise: float = 0.0  # training noise on input poses: std in normalized [0, 1] units
    image_noise: float = 0.0  # training noise on input images: std in 0..255 pixel values
    image_weight: float = 0.0  # ours, off in the paper: weight of the points-to-image reconstruction (MSE)
    input_ratio: float = 1.0  # ours, 1 in the paper: share of the true pose in each training input (eipl input_param)
    image_decoder: str = "heatmap"  # ours: how the reconstruction draws the points, "heatmap" or "linear"
    heatmap_sigma: float = 0.05  # ours: the heatmaps' std, normalized: 1.6 px across, 1 px down at 32 x 20
    point_noise: float = 0.0  # ours: std of one offset per episode on the points the LSTM reads, normalized [0, 1]
    decode: str = "mode"  # pose distribution to value: "mode" (the paper's peak), "mean", "fit" (wide sigma_bins)
    shift_m: float = 0.0  # ours: per-episode shift of the motion along Y, uniform in +-shift_m [m] (see qdm_spec)
    shift_point_x_per_m: float = 1.21  # the points' x per metre of Y: measured on the stack head camera (qdm_spec)

    def __post_init__(self) -> None:
        checks = {"points": self.points >= 1, "modality_hidden": self.modality_hidden >= 1,
                  "union_hidden": self.union_hidden >= 1, "bins": self.bins >= 2,
                  "sigma_bins": self.sigma_bins > 0, "horizon": self.horizon >= 1,
                  "temperature": self.temperature > 0, "pose_noise": self.pose_noise >= 0,
                  "image_noise": self.image_noise >= 0, "image_weight": self.image_weight >= 0,
                  "input_ratio": 0 <= self.input_ratio <= 1,
                  "image_decoder": self.image_decoder in IMAGE_DECODERS, "heatmap_sigma": self.heatmap_sigma > 0,
                  "point_noise": self.point_noise >= 0, "decode": self.decode in DECODES,
                  "shift_m": self.shift_m >= 0}
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            from train.errors import TrainError

            raise TrainError(f"qdm: invalid {', '.join(f'{n}={getattr(self, n)}' for n in bad)}")


class PointEncoder(nn.Module):
    """(B, 3, H, W) images in [0, 1] -> (B, K, 2) attention points: three 3x3 convolutions, spatial softmax."""

    def __init__(self, points: int, temperature: float) -> None:
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv2d(3, 16, 3), nn.LeakyReLU(inplace=True),  # in place: the backward needs the conv's input only
            nn.Conv2d(16, 32, 3), nn.LeakyReLU(inplace=True),
            nn.Conv2d(32, points, 3),
        )
        self.softmax = SpatialSoftmax(temperature)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.softmax(self.convs(channels_last(images)))


class HeatmapDecoder(nn.Module):
    """(..., 2K) points (x, y) in [0, 1] -> (..., h*w) grey frames: heatmaps, three 3x3 convolutions, background."""

    def __init__(self, points: int, size: tuple[int, int], sigma: float) -> None:
        super().__init__()
        self.points = points
        self.heatmap = InverseSpatialSoftmax(*size, sigma)
        self.convs = nn.Sequential(
            nn.Conv2d(points, 16, 3, padding=1), nn.LeakyReLU(inplace=True),
            nn.Conv2d(16, 16, 3, padding=1), nn.LeakyReLU(inplace=True),
            nn.Conv2d(16, 1, 3, padding=1),
        )
        self.background = nn.Parameter(torch.zeros(size[0] * size[1]))  # what never moves costs no point

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        lead = points.shape[:-1]
        heat = self.heatmap(points.reshape(-1, self.points, 2))
        return (self.convs(channels_last(heat)).flatten(1) + self.background).reshape(*lead, -1)


class QDMRNN(nn.Module):
    """The network. `forward` runs a whole teacher-forced sequence; `step` one inference step."""

    def __init__(self, config: QDMConfig, image_hw: tuple[int, int] | None = None) -> None:
        super().__init__()
        self.config = config
        k2 = 2 * config.points
        self.encoder = PointEncoder(config.points, config.temperature)
        self.image_decoder: nn.Module | None = None
        if config.image_weight > 0:
            if image_hw is None:
                raise ValueError("qdm: image_weight > 0 needs the frames' image_hw")
            self.recon_hw = reconstruction_size(image_hw)
            if config.image_decoder == "heatmap":
                self.image_decoder = HeatmapDecoder(config.points, self.recon_hw, config.heatmap_sigma)
            else:
                self.image_decoder = nn.Linear(k2, self.recon_hw[0] * self.recon_hw[1])
        if config.hierarchy:
            self.rnn: nn.Module = HierarchicalLSTM([k2, POSE_DIMS], [config.modality_hidden] * 2, config.union_hidden)
            pt_hidden = pose_hidden = config.modality_hidden
        else:
            flat = 2 * config.modality_hidden  # as many units as the two modality LSTMs together
            self.rnn = FlatLSTM([k2, POSE_DIMS], flat)
            pt_hidden = pose_hidden = flat
        self.point_head = nn.Linear(pt_hidden, k2)
        outputs = config.horizon * POSE_DIMS * (config.bins if config.softmax else 1)
        self.pose_head = nn.Linear(pose_hidden, outputs)
        unit = torch.zeros(POSE_DIMS), torch.ones(POSE_DIMS)  # poses are normalized to [0, 1] before
        self.transform = SoftmaxTransform(*unit, bins=config.bins, sigma_bins=config.sigma_bins)

    def initial_state(self, batch: int, device: torch.device | None = None) -> list:
        return self.rnn.initial_state(batch, device)

    def _decode(self, outputs: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        h_pt, h_pose = outputs
        return torch.sigmoid(self.point_head(h_pt)), self._pose_outputs(h_pose)

    def _pose_outputs(self, h_pose: torch.Tensor) -> torch.Tensor:
        """(..., hidden) -> (..., T, 3, N) logits, or (..., T, 3) values without the softmax transformation."""
        poses = self.pose_head(h_pose)
        per_value = (self.config.bins,) if self.config.softmax else ()
        return poses.view(*poses.shape[:-1], self.config.horizon, POSE_DIMS, *per_value)

    def forward(self, images: torch.Tensor, poses: torch.Tensor,
                point_noise: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """images (B, S+1, 3, H, W) in [0, 1] (frames 0, T, .., S*T); poses (B, S, 3) normalized.

        `point_noise` (B, S or 1, 2K), if given, is added to the points the LSTM reads, not to the returned
        ones that the point and image losses compare against.

        Returns encoded points (B, S+1, 2K), decoded points (B, S, 2K) for frames T..S*T,
        and pose outputs (B, S, T, 3, N) logits (or (B, S, T, 3) values without softmax).
        """
        batch, frames = images.shape[:2]
        encoded = self.encoder(images.flatten(0, 1)).reshape(batch, frames, -1)  # one CNN call for all frames
        seen = encoded[:, :-1] if point_noise is None else encoded[:, :-1] + point_noise
        state = self.initial_state(batch, images.device)
        hidden_pt, hidden_pose = [], []
        ratio, own_outputs = self.config.input_ratio, []  # with input_ratio < 1 the pose head runs in the loop
        for s in range(frames - 1):
            pose = poses[:, s]
            if own_outputs:
                pose = ratio * pose + (1 - ratio) * self._mean_pose(own_outputs[-1][:, -1])
            (h_pt, h_pose), state = self.rnn([seen[:, s], pose], state)
            hidden_pt.append(h_pt)
            hidden_pose.append(h_pose)
            if ratio < 1:
                own_outputs.append(self._pose_outputs(h_pose))
        points = torch.sigmoid(self.point_head(torch.stack(hidden_pt, 1)))
        if own_outputs:  # computed step by step already: not again
            return encoded, points, torch.stack(own_outputs, 1)
        # the pose head runs once over all steps: one (B*S, hidden) x (hidden, T*3*N) product, not S small ones
        return encoded, points, self._pose_outputs(torch.stack(hidden_pose, 1))

    def decode_poses(self, logits: torch.Tensor) -> torch.Tensor:
        """(..., 3, N) logits -> (..., 3) normalized values, by the config's decode: the peak's window
        (the paper's), the whole distribution's mean, which lands between two modes in proportion, or the
        value whose encoding fits it best (for wide Gaussians, whose flat tops make the peak jump)."""
        if self.config.decode == "mean":
            return self._mean_pose(logits)
        if self.config.decode == "fit":
            return self.transform.decode_fit(torch.softmax(logits, dim=-1))
        return self.transform.decode(torch.softmax(logits, dim=-1))

    def _mean_pose(self, outputs: torch.Tensor) -> torch.Tensor:
        """(B, 3, N) logits (or (B, 3) values) of one predicted pose -> (B, 3) normalized: the distributions'
        means, differentiable (the decoded mode is not)."""
        if not self.config.softmax:
            return outputs
        return (torch.softmax(outputs, dim=-1) * self.transform.centres).sum(-1)

    @torch.no_grad()
    def step(self, image: torch.Tensor, pose: torch.Tensor, state: list) -> tuple[torch.Tensor, torch.Tensor, list]:
        """One inference step: image (B, 3, H, W) in [0, 1], pose (B, 3) normalized.

        Returns the poses (B, T, 3) normalized, the attention points at t+T (B, K, 2), the new state.
        """
        encoded = self.encoder(image).flatten(1)
        outputs, state = self.rnn([encoded, pose], state)
        points, poses = self._decode(outputs)
        if self.config.softmax:
            poses = self.decode_poses(poses)
        return poses, points.view(-1, self.config.points, 2), state


def reconstruction_size(image_hw: tuple[int, int]) -> tuple[int, int]:
    """The (H, W) of the grey frames the points are decoded to: half the camera's."""
    return max(image_hw[0] // 2, 1), max(image_hw[1] // 2, 1)


def reconstruction_target(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(B, F, 3, H, W) frames in [0, 1] -> (B, F, h*w): grey, area-resampled to `size`."""
    grey = images.mean(2)
    return nn.functional.adaptive_avg_pool2d(grey, size).flatten(2)


def qdm_losses(network: QDMRNN, outputs: tuple[torch.Tensor, ...], targets: torch.Tensor,
               mask: torch.Tensor, images: torch.Tensor | None = None,
               point_shift: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Per-sequence losses (B,) of `outputs = network(images, poses)`: targets (B, S, T, 3) normalized, mask (B, S).

    Means are over the valid steps of each sequence (mask 1), so padding costs nothing.
    `images` (the network's input frames) are needed only for the reconstruction (image_weight > 0).
    `point_shift` (B, 1, 2K), if given, moves the encoded points that the decoded ones are compared with
    (the scene moved along Y: qdm_spec's shift); the reconstruction draws the frames from the unmoved ones.
    """
    config = network.config
    encoded, decoded, pose_out = outputs
    steps = mask.sum(1).clamp_min(1)
    point_target = encoded[:, 1:] if point_shift is None else encoded[:, 1:] + point_shift
    point_error = ((decoded - point_target) ** 2).mean(-1)  # (B, S); both sides get gradients (paper 000)
    point_loss = (point_error * mask).sum(1) / steps
    if config.softmax:
        target_dist = network.transform.encode(targets)  # (B, S, T, 3, N)
        cross_entropy = -(target_dist * torch.log_softmax(pose_out, dim=-1)).sum(-1)  # (B, S, T, 3)
        pose_loss = (cross_entropy.mean((-1, -2)) * mask).sum(1) / steps
    else:
        pose_loss = (((pose_out - targets) ** 2).mean((-1, -2)) * mask).sum(1) / steps
    total = config.point_weight * point_loss + config.pose_weight * pose_loss
    losses = {}
    if network.image_decoder is not None:
        if images is None:
            raise ValueError("qdm: image_weight > 0 needs the input images for its loss")
        frames = images[:, :-1]  # frames 0..S-1: the valid ones are those of the valid steps
        target = reconstruction_target(frames, network.recon_hw)
        image_error = ((network.image_decoder(encoded[:, :-1]) - target) ** 2).mean(-1)
        losses["image"] = (image_error * mask).sum(1) / steps
        total = total + config.image_weight * losses["image"]
    with torch.no_grad():  # what the loss means for the robot: decoded pose error, normalized units
        values = network.decode_poses(pose_out) if config.softmax else pose_out
        pose_error = (((values - targets).abs().mean((-1, -2))) * mask).sum(1) / steps
    return {"loss": total, "points": point_loss, "pose": pose_loss, **losses, "pose_error": pose_error}
