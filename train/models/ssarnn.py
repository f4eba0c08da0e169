"""Stochastic SARNN (paper 001): stereo attention points, hierarchical LSTM, joint means and variances.

Per frame, one CNN (shared by the left and right images, paper 001 Sec. III-B)
turns each image into K attention points (spatial softmax) and K feature maps.
The points of both images go into one modality LSTM, the 9 joint values
(8 arm joints + gripper, normalized to [-1, 1]) into another, with a union LSTM
above (Sec. III-D). Out come the decoder points of t+1, whose Gaussian heatmaps
weight the feature maps of frame t before transposed convolutions draw the
images of t+1 (SARNN), and the joints of t+1 as a mean (tanh) and a variance
(exp) (Sec. III-C).

Overlap restriction (Sec. III-F): in stereo, points live only in the columns
the two images share: the right `overlap` columns of the left image, the left
`overlap` columns of the right one. Encoder points get it by a softmax over those
columns alone, decoder points by a sigmoid scaled into them, so no point can
leave. Inside the networks and the losses a point's x is measured across its
overlap window (0 = the window's first column, 1 = its last), so the same scene
point at the towel's depth has the same x in both images: that is what the
disparity losses (eq. 6-11) compare. Mono runs use the whole image as the window.

Training is teacher-forced full-sequence BPTT. Only the LSTMs run inside the time
loop: the attention-point CNN runs over all frames of a batch before it, the
feature CNN, heatmaps and decoder over all steps after it, in calls of
`cnn_chunk` frames (`frame_by_frame=True` runs them inside the time loop instead,
the reference of bench/train_ssarnn.py). The convolutions run in channels-last
memory and the decoder's transposed convolutions as the convolutions they equal
(`ConvTranspose2dAsConv`): the same math and parameters, measured faster on CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from train.errors import TrainError
from train.layers import ConvTranspose2dAsConv, FlatLSTM, HierarchicalLSTM, InverseSpatialSoftmax, channels_last
from train.layers.spatial_softmax import pixel_grid

JOINT_DIMS = 9  # paper 001, Sec. IV-A: 8 arm joints and the gripper
PAPER_OVERLAP_PX = 41  # paper 001, Sec. III-F: of 64 columns


@dataclass
class SSARNNConfig:
    """Hyper-parameters. Paper 001 gives the structure and the training settings, not the sizes nor the
    alphas: sizes follow SARNN (its ref. [9]: 5 points, 3x3 convolutions of 16 and 32 channels) and
    the alphas are ours, chosen so the terms start at comparable sizes."""

    camera: str = "stereo"  # "stereo" (left + right) or "mono" (left only)
    variance: bool = True  # predict the joints' variance and train with the Gaussian NLL (eq. 4)
    disparity: bool = True  # add the stereo disparity losses (eq. 6-11)
    overlap_px: int | None = None  # overlap columns; None: the dataset manifest's stereo.overlap_px, else 41
    points: int = 5  # K attention points per image
    channels: tuple[int, int] = (16, 32)  # the CNN's two hidden widths
    point_hidden: int = 50  # modality LSTM of the attention points
    joint_hidden: int = 50  # modality LSTM of the joints
    union_hidden: int = 20  # the union LSTM above them
    hierarchy: bool = True  # False: one LSTM over everything (not in paper 001's matrix)
    temperature: float = 0.01  # spatial softmax
    heatmap_sigma: float = 0.1  # inverse spatial softmax, in image widths
    alpha_image: float = 0.1  # alpha_I, eq. 1
    alpha_point: float = 0.1  # alpha_P, eq. 2-3
    alpha_joint: float = 1.0  # alpha_J, eq. 4
    alpha_x: float = 0.1  # eq. 8-9
    alpha_y: float = 0.1  # eq. 6-7
    min_log_var: float = -12.0  # the predicted log variance is clamped from below (normalized units)
    image_noise: float = 0.0  # training noise on input images, std in 0..255 pixel values
    joint_noise: float = 0.0  # training noise on input joints, std in normalized [-1, 1] units
    cnn_chunk: int = 16  # frames per CNN call in training (measured best, 14-16); 0: all B x T frames in one call

    def __post_init__(self) -> None:
        self.channels = tuple(int(c) for c in self.channels)  # config.json gives a list back
        checks = {"camera": self.camera in ("stereo", "mono"), "points": self.points >= 1,
                  "channels": len(self.channels) == 2 and min(self.channels) >= 1,
                  "overlap_px": self.overlap_px is None or self.overlap_px >= 2,
                  "temperature": self.temperature > 0, "heatmap_sigma": self.heatmap_sigma > 0,
                  "image_noise": self.image_noise >= 0, "joint_noise": self.joint_noise >= 0,
                  "cnn_chunk": self.cnn_chunk >= 0}
        checks.update({n: getattr(self, n) >= 0 for n in ("alpha_image", "alpha_point", "alpha_joint",
                                                           "alpha_x", "alpha_y")})
        checks.update({n: getattr(self, n) >= 1 for n in ("point_hidden", "joint_hidden", "union_hidden")})
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise TrainError(f"ssarnn: invalid {', '.join(f'{n}={getattr(self, n)!r}' for n in bad)}")
        if self.disparity and self.camera == "mono":
            raise TrainError("ssarnn: the disparity constraint needs two cameras (--camera stereo or --no-disparity)")

    @property
    def cameras(self) -> tuple[str, ...]:
        return ("left", "right") if self.camera == "stereo" else ("left",)


def gaussian_nll(mean: torch.Tensor, log_var: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Paper 001, eq. 4 per element: ln(2 pi var) / 2 + (y - mean)^2 / (2 var), with var = exp(log_var).

    The paper writes the log-likelihood (both terms negative); the loss minimized is its negative.
    """
    return 0.5 * (torch.log(torch.tensor(2 * torch.pi)) + log_var + (target - mean) ** 2 * torch.exp(-log_var))


class Windows(nn.Module):
    """The overlap columns of each camera and the maps between window and image coordinates.

    A point is (x, y): x across its window (0 first column, 1 last), y down the image (0 top row, 1 bottom).
    """

    def __init__(self, cameras: int, width: int, overlap: int) -> None:
        super().__init__()
        if not 2 <= overlap <= width:
            raise TrainError(f"ssarnn: overlap of {overlap} columns does not fit images {width} wide")
        starts = [width - overlap, 0] if cameras == 2 else [0]  # left: its right columns; right: its left ones
        overlap = overlap if cameras == 2 else width
        columns = torch.arange(width)
        mask = torch.stack([(columns >= s) & (columns < s + overlap) for s in starts])  # (C, W)
        self.register_buffer("mask", mask, persistent=False)
        self.register_buffer("start", torch.tensor(starts, dtype=torch.float32) / (width - 1), persistent=False)
        self.span = (overlap - 1) / (width - 1)  # window width in image widths

    def to_image(self, points: torch.Tensor) -> torch.Tensor:
        """(..., C, K, 2) window points -> image points in [0, 1]."""
        x = self.start[:, None] + points[..., 0] * self.span
        return torch.stack([x, points[..., 1]], dim=-1)

    def to_window(self, points: torch.Tensor) -> torch.Tensor:
        x = (points[..., 0] - self.start[:, None]) / self.span
        return torch.stack([x, points[..., 1]], dim=-1)


class StereoEncoder(nn.Module):
    """(N, C, 3, H, W) images in [0, 1] -> points (N, C, K, 2) in window coordinates, features (N, C, K, H, W).

    One CNN for every camera (the weights are shared); each camera's softmax sees only its window's columns.
    `attend` and `describe` compute the two halves apart: training needs the points of every frame before the
    time loop, the features only after it, with the decoder.
    """

    def __init__(self, config: SSARNNConfig, windows: Windows) -> None:
        super().__init__()
        a, b, k = *config.channels, config.points
        # in-place activations: a convolution's backward needs its input, not its output, so the output can be
        # overwritten; that halves the feature maps kept for the backward pass
        self.points = nn.Sequential(nn.Conv2d(3, a, 3, padding=1), nn.LeakyReLU(inplace=True),
                                    nn.Conv2d(a, b, 3, padding=1), nn.LeakyReLU(inplace=True),
                                    nn.Conv2d(b, k, 3, padding=1))
        self.features = nn.Sequential(nn.Conv2d(3, a, 3, padding=1), nn.LeakyReLU(inplace=True),
                                      nn.Conv2d(a, b, 3, padding=1), nn.LeakyReLU(inplace=True),
                                      nn.Conv2d(b, k, 3, padding=1), nn.LeakyReLU(inplace=True))
        self.windows, self.temperature = windows, config.temperature

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.attend(images), self.describe(images)

    def attend(self, images: torch.Tensor) -> torch.Tensor:
        """(N, C, 3, H, W) -> attention points (N, C, K, 2) in window coordinates."""
        n, c, _, h, w = images.shape
        flat = channels_last(images.reshape(n * c, 3, h, w))  # both cameras through one CNN call
        maps = self.points(flat).contiguous().view(n, c, -1, h, w) / self.temperature
        maps = maps.masked_fill_(~self.windows.mask[None, :, None, None, :], float("-inf"))
        weights = torch.softmax(maps.flatten(-2), dim=-1).view_as(maps)
        x, y = pixel_grid(h, w, images.device, images.dtype)
        image_points = torch.stack([(weights.sum(-2) * x).sum(-1), (weights.sum(-1) * y).sum(-1)], dim=-1)
        return self.windows.to_window(image_points)

    def describe(self, images: torch.Tensor) -> torch.Tensor:
        """(N, C, 3, H, W) -> feature maps (N, C, K, H, W) (channels-last within each image)."""
        n, c, _, h, w = images.shape
        return self.features(channels_last(images.reshape(n * c, 3, h, w))).view(n, c, -1, h, w)


class ImageDecoder(nn.Module):
    """Decoder points (N, C, K, 2) (window coordinates) and features (N, C, K, H, W) -> images (N, C, 3, H, W)."""

    def __init__(self, config: SSARNNConfig, windows: Windows, height: int, width: int) -> None:
        super().__init__()
        a, b, k = *config.channels, config.points
        self.heatmap = InverseSpatialSoftmax(height, width, config.heatmap_sigma)
        self.convs = nn.Sequential(ConvTranspose2dAsConv(k, b, 3, padding=1), nn.LeakyReLU(inplace=True),
                                   ConvTranspose2dAsConv(b, a, 3, padding=1), nn.LeakyReLU(inplace=True),
                                   ConvTranspose2dAsConv(a, 3, 3, padding=1), nn.Sigmoid())
        self.windows = windows

    def forward(self, points: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        n, c, k, h, w = features.shape
        heat = self.heatmap(self.windows.to_image(points).reshape(n * c, k, 2))
        drawn = self.convs[:-1](channels_last(heat * features.reshape(n * c, k, h, w)))
        # the sigmoid (convs[-1]) after leaving channels-last: the loss's gradient comes back in the default
        # layout, and an elementwise backward over two layouts was measured 4x slower than over one
        return self.convs[-1](drawn.contiguous()).view(n, c, 3, h, w)


class StochasticSARNN(nn.Module):
    """The network: `forward` runs a teacher-forced sequence, `step` one inference step."""

    def __init__(self, config: SSARNNConfig, image_hw: tuple[int, int], overlap_px: int) -> None:
        super().__init__()
        self.config, self.cams = config, len(config.cameras)
        height, width = image_hw
        self.windows = Windows(self.cams, width, overlap_px)
        self.encoder = StereoEncoder(config, self.windows)
        self.decoder = ImageDecoder(config, self.windows, height, width)
        point_dims = 2 * config.points * self.cams
        inputs = [point_dims, JOINT_DIMS]
        if config.hierarchy:
            self.rnn: nn.Module = HierarchicalLSTM(inputs, [config.point_hidden, config.joint_hidden],
                                                   config.union_hidden)
            point_hidden, joint_hidden = config.point_hidden, config.joint_hidden
        else:
            self.rnn = FlatLSTM(inputs, config.point_hidden + config.joint_hidden)
            point_hidden = joint_hidden = config.point_hidden + config.joint_hidden
        self.point_head = nn.Linear(point_hidden, point_dims)
        self.mean_head = nn.Linear(joint_hidden, JOINT_DIMS)
        self.var_head = nn.Linear(joint_hidden, JOINT_DIMS) if config.variance else None

    def initial_state(self, batch: int, device: torch.device | None = None) -> list:
        return self.rnn.initial_state(batch, device)

    def compile_parts(self) -> None:
        """Run the CNN parts (attention points with their softmax, features, decoder) through torch.compile.

        Both forward paths call exactly these three, so batched and frame-by-frame training and `step` all use
        them; the LSTM loop stays eager (compiling it would unroll every time step). Static shapes: one kernel
        set per chunk shape (a sequence's last, shorter chunk compiles once more). The parameters are the
        module's own, so the state dict is unchanged. Measured on a 2-core CPU (bench/train_ssarnn.py --compile,
        README): 0.98-1.36x the eager frames/s, after 8-80 s of compiling; untried on a GPU.
        """
        self.encoder.attend = torch.compile(self.encoder.attend, dynamic=False)
        self.encoder.describe = torch.compile(self.encoder.describe, dynamic=False)
        self.decoder.forward = torch.compile(self.decoder.forward, dynamic=False)

    def _heads(self, h_point: torch.Tensor, h_joint: torch.Tensor) -> tuple[torch.Tensor, ...]:
        points = torch.sigmoid(self.point_head(h_point)).view(*h_point.shape[:-1], self.cams, -1, 2)
        mean = torch.tanh(self.mean_head(h_joint))
        if self.var_head is None:
            return points, mean, None
        return points, mean, self.var_head(h_joint).clamp_min(self.config.min_log_var)

    def forward(self, images: torch.Tensor, joints: torch.Tensor, frame_by_frame: bool = False) -> dict:
        """images (B, T, C, 3, H, W) in [0, 1], joints (B, T, 9) normalized; steps t = 0..T-2 predict t+1.

        Returns encoder points (B, T, C, K, 2) of every frame, decoder points (B, T-1, C, K, 2), predicted
        images (B, T-1, C, 3, H, W), joint means (B, T-1, 9) and log variances (or None).
        """
        batch, frames = images.shape[:2]
        if frame_by_frame:
            return self._forward_frame_by_frame(images, joints)
        encoded = self._chunked(self.encoder.attend, images.flatten(0, 1)).view(batch, frames, self.cams, -1, 2)
        state = self.initial_state(batch, images.device)
        hidden_point, hidden_joint = [], []
        for t in range(frames - 1):  # only the LSTMs depend on the state; everything else runs outside the loop
            (h_point, h_joint), state = self.rnn([encoded[:, t].flatten(1), joints[:, t]], state)
            hidden_point.append(h_point)
            hidden_joint.append(h_joint)
        decoded, mean, log_var = self._heads(torch.stack(hidden_point, 1), torch.stack(hidden_joint, 1))
        # the feature CNN with the decoder, chunk by chunk: frame t's features only weight the heatmaps of step t
        predicted = self._chunked(self._draw, decoded.flatten(0, 1), images[:, :-1].flatten(0, 1))
        return {"encoded": encoded, "decoded": decoded, "images": predicted.view(batch, frames - 1,
                                                                                 *predicted.shape[1:]),
                "mean": mean, "log_var": log_var}

    def _draw(self, points: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
        """Decoder points (N, C, K, 2) of t+1 and the images (N, C, 3, H, W) of t -> predicted images of t+1."""
        return self.decoder(points, self.encoder.describe(images))

    def _chunked(self, module: nn.Module, *inputs: torch.Tensor):
        """`module` over the frames (dim 0) of `inputs` in calls of `cnn_chunk` frames, outputs concatenated."""
        size = self.config.cnn_chunk
        if size == 0 or inputs[0].shape[0] <= size:
            return module(*inputs)
        parts = [module(*chunk) for chunk in zip(*(x.split(size) for x in inputs), strict=True)]
        if isinstance(parts[0], tuple):
            return tuple(torch.cat(p) for p in zip(*parts, strict=True))
        return torch.cat(parts)

    def _forward_frame_by_frame(self, images: torch.Tensor, joints: torch.Tensor) -> dict:
        state = self.initial_state(images.shape[0], images.device)
        outputs: dict[str, list] = {"encoded": [], "decoded": [], "images": [], "mean": [], "log_var": []}
        for t in range(images.shape[1]):
            encoded, features = self.encoder(images[:, t])
            outputs["encoded"].append(encoded)
            if t == images.shape[1] - 1:
                break
            (h_point, h_joint), state = self.rnn([encoded.flatten(1), joints[:, t]], state)
            decoded, mean, log_var = self._heads(h_point, h_joint)
            for key, value in zip(("decoded", "mean", "log_var"), (decoded, mean, log_var), strict=True):
                outputs[key].append(value)
            outputs["images"].append(self.decoder(decoded, features))
        return {k: None if v[0] is None else torch.stack(v, 1) for k, v in outputs.items()}

    @torch.no_grad()
    def step(self, images: torch.Tensor, joints: torch.Tensor, state: list) -> tuple[dict, list]:
        """One inference step: images (B, C, 3, H, W) in [0, 1] of frame t, joints (B, 9) normalized.

        Returns {encoded, decoded (B, C, K, 2) window points, images (B, C, 3, H, W) of t+1, mean (B, 9),
        log_var (B, 9) or None} and the new state.
        """
        encoded, features = self.encoder(images)
        (h_point, h_joint), state = self.rnn([encoded.flatten(1), joints], state)
        decoded, mean, log_var = self._heads(h_point, h_joint)
        return {"encoded": encoded, "decoded": decoded, "images": self.decoder(decoded, features),
                "mean": mean, "log_var": log_var}, state


def _masked_mean(error: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, S, ...) errors -> (B,) means over the valid steps (mask (B, S)) and the trailing dimensions."""
    per_step = error.flatten(2).mean(-1) if error.dim() > 2 else error
    return (per_step * mask).sum(1) / mask.sum(1).clamp_min(1)


def disparity_losses(points: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 6-9 for one point set (B, S, 2, K, 2) (left, right) in window coordinates: per-sample MSE (B,)
    between the left and right x (eq. 8/9) and y (eq. 6/7), point k of the left against point k of the right
    (the shared CNN makes channel k the same detector in both images)."""
    diff = points[:, :, 0] - points[:, :, 1]  # (B, S, K, 2)
    return _masked_mean(diff[..., 0] ** 2, mask), _masked_mean(diff[..., 1] ** 2, mask)


def ssarnn_losses(network: StochasticSARNN, outputs: dict, images: torch.Tensor, joints: torch.Tensor,
                  mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-sample losses (B,): images (B, T, C, 3, H, W) and joints (B, T, 9) as given to forward, mask (B, T-1).

    loss = alpha_I eq.1 + alpha_P (eq.2 + eq.3) + alpha_J eq.4 (MSE without variance) [+ eq.6-9 in stereo
    with the disparity constraint]. Also reported: the joint error |mean - target| in normalized units.
    """
    config = network.config
    encoded, decoded = outputs["encoded"], outputs["decoded"]
    image_loss = _masked_mean((outputs["images"] - images[:, 1:]) ** 2, mask) * network.cams  # eq. 1: sum of both
    point_loss = _masked_mean((decoded - encoded[:, 1:]) ** 2, mask) * network.cams  # eq. 2 + 3
    target, mean = joints[:, 1:], outputs["mean"]
    if outputs["log_var"] is not None:
        joint_loss = _masked_mean(gaussian_nll(mean, outputs["log_var"], target), mask)
    else:
        joint_loss = _masked_mean((mean - target) ** 2, mask)
    losses = {"image": image_loss, "points": point_loss, "joints": joint_loss}
    total = config.alpha_image * image_loss + config.alpha_point * point_loss + config.alpha_joint * joint_loss
    if config.disparity and network.cams == 2:
        ep_x, ep_y = disparity_losses(encoded[:, :-1], mask)  # encoder points of the input frames 0..T-2
        dp_x, dp_y = disparity_losses(decoded, mask)
        losses["disparity"] = config.alpha_x * (ep_x + dp_x) + config.alpha_y * (ep_y + dp_y)  # eq. 10
        total = total + losses["disparity"]  # eq. 11
    with torch.no_grad():
        losses["joint_error"] = _masked_mean((mean - target).abs(), mask)
    return {"loss": total, **losses}
