"""Type stubs of the native module straighten._straighten (re-exported by straighten)."""

import os
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

#: An image: a numpy array (H x W grey, H x W x 2 grey and alpha, H x W x 3 RGB, H x W x 4 RGBA;
#: uint8, uint16 or float32 in [0, 1]; C-contiguous), or the path of an image file.
ImageLike = Union[npt.NDArray[np.uint8], npt.NDArray[np.uint16], npt.NDArray[np.float32], str, "os.PathLike[str]"]
#: An N x 2 array (or nested sequence) of (x, y) pixel positions.
PointsLike = Union[npt.ArrayLike, Sequence[Sequence[float]]]

class Error(Exception):
    """Base class of every error raised by straighten."""

class NoAdapter(Error):
    """No GPU adapter (or software driver such as lavapipe) was found."""

class DeviceError(Error):
    """The device could not be created from the adapter."""

class GpuError(Error):
    """The GPU reported an error (validation, out of memory) while running a stage."""

class DeviceLost(Error):
    """The GPU device was lost; create a new Corrector."""

class TooLarge(Error):
    """The image exceeds a limit of the adapter."""

class TooSmall(Error):
    """The image is too small to hold any line (at least 8x8 pixels are needed)."""

class InvalidParameter(Error):
    """A parameter is unknown, of the wrong type, or out of its range (NaN included)."""

class EstimationFailed(Error):
    """The estimate could not be made: too few edges, lines or points."""

class Unreliable(EstimationFailed):
    """The estimate was made but the gate refused it: the message names the test and the figure."""

class NoLinesFound(EstimationFailed):
    """No edges or no lines were found in the image."""

class NotInvertible(Error):
    """The model is not one-to-one over the image, so it cannot be inverted."""

class InvalidModel(Error):
    """A model (JSON text, file or object) is invalid or does not fit the image."""

class DecodeError(Error):
    """An image file could not be read or decoded (including a missing file)."""

class FileError(Error):
    """A file could not be read or written."""

class InvalidImage(Error):
    """An array straighten cannot take: wrong dtype, shape or memory layout, or NaN pixels."""

def read_image(path: Union[str, "os.PathLike[str]"]) -> npt.NDArray[Any]:
    """Read an image file as the CLI reads it (EXIF orientation applied) into a numpy array of
    its own type: H x W, H x W x 2, x 3 or x 4; uint8, uint16 or float32.

    Raises DecodeError (a missing or unreadable file included)."""

class Model:
    """A two-parameter radial distortion model with its centre, in pixels of its image.

    A model maps a distorted point p to its undistorted position
    u = c + (p - c) * L(|p - c|), with L(r) = 1 / (1 + k1 r^2 + k2 r^4) (division) or
    1 + k1 r^2 + k2 r^4 (polynomial) and c = (cx, cy); pixel (column i, row j) is at (i, j).
    """

    def __init__(
        self,
        type: Literal["division", "polynomial"],
        k1: float,
        k2: float,
        cx: float,
        cy: float,
        width: Optional[int] = None,
        height: Optional[int] = None,
        circle: Optional[Tuple[float, float, float]] = None,
    ) -> None:
        """Raises InvalidModel for an unknown type, a non-finite number, half a size or a bad
        circle. `circle` (x, y, r): the image circle of a circular fisheye, over which alone the
        model is defined (its p1, its invertibility, its correction)."""
    @staticmethod
    def from_json(text: str) -> "Model":
        """Read a model from JSON text: a line of `straighten estimate --json`, a <stem>.json
        written by `straighten correct`, or a bare {"type", "k1", "k2", "cx", "cy"} object.

        Raises InvalidModel."""
    @staticmethod
    def load(path: Union[str, "os.PathLike[str]"]) -> "Model":
        """Read a model file written by the CLI (see from_json). Raises FileError, InvalidModel."""
    def to_json(self) -> str:
        """{"width", "height", "model": {the CLI's model object, with p1 and p2}} when the size
        is known (a file `straighten apply --model` and `export` read), else a bare model."""
    @property
    def type(self) -> Literal["division", "polynomial"]: ...
    @property
    def k1(self) -> float:
        """Coefficient of r^2 (pixels^-2)."""
    @property
    def k2(self) -> float:
        """Coefficient of r^4 (pixels^-4)."""
    @property
    def circle(self) -> Optional[Tuple[float, float, float]]:
        """The image circle (x, y, r) the model is defined over, or None (the whole frame)."""
    @property
    def cx(self) -> float:
        """Distortion centre, x (column)."""
    @property
    def cy(self) -> float:
        """Distortion centre, y (row)."""
    @property
    def width(self) -> Optional[int]:
        """Width of the image the model is for, or None."""
    @property
    def height(self) -> Optional[int]:
        """Height of the image the model is for, or None."""
    @property
    def p1(self) -> Optional[float]:
        """Normalised parameter at the furthest corner, or None without the size."""
    @property
    def p2(self) -> Optional[float]:
        """Normalised parameter at half that distance, or None without the size."""
    def is_invertible(self, width: Optional[int] = None, height: Optional[int] = None) -> bool:
        """Is the model one-to-one over a width x height image (default: its own)?"""
    def undistort_points(self, pts: PointsLike) -> npt.NDArray[np.float64]:
        """N x 2 distorted (x, y) positions to their undistorted positions. CPU only.

        Raises InvalidParameter for anything but an N x 2 array of numbers."""
    def distort_points(self, pts: PointsLike) -> npt.NDArray[np.float64]:
        """The inverse of undistort_points (on the radii where the model is one-to-one; NaN
        where no distorted point maps there). CPU only."""
    def to_opencv(self, focal: Optional[float] = None) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(K, dist) of OpenCV's rational model fitted to this one, for cv2.undistort: K is
        3 x 3, dist holds (k1, k2, p1, p2, k3, k4, k5, k6); what `straighten export --to opencv`
        writes. focal (pixels) defaults to 1.2 x the larger side. Needs the image size.

        Raises InvalidModel (no size), InvalidParameter (focal), NotInvertible."""
    def __eq__(self, other: object) -> bool: ...

class Estimate:
    """The result of Corrector.estimate."""

    @property
    def model(self) -> Model:
        """The distortion model, with the image size."""
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def lines(self) -> List[npt.NDArray[np.float64]]:
        """The detected lines: one N x 2 array of (x, y) input-image points per line."""
    @property
    def points(self) -> int:
        """Number of points on the lines."""
    @property
    def error(self) -> float:
        """Mean squared distance from the corrected points to their lines, pixels^2."""
    @property
    def hough_p(self) -> float:
        """Normalised distortion parameter of the best slice of the first Hough call."""
    @property
    def start_p(self) -> Optional[float]:
        """The slice the model was refined from when it is not hough_p (the top of the range,
        where the first call's v_i was as high, or where the model from hough_p was refused for
        its shape), else None."""
    @property
    def refused_start(self) -> Optional[Dict[str, Any]]:
        """Where the model from hough_p was refused for its shape and the one from start_p kept:
        the first model's test and figure, and the start p; else None."""
    @property
    def centre_fallback(self) -> Optional[Dict[str, float]]:
        """Where the model's centre was held at the image centre (or the image circle's) because
        the optimised one was not significantly elsewhere: the optimised centre cx, cy, its
        distance in sigma (significance) and the limit; else None."""
    @property
    def frame(self) -> Optional[Dict[str, Any]]:
        """The thin frame or band found around the picture, whose rim's edge points were
        dropped: the picture's x0, y0, x1, y1, the framed sides ("left", "top", "right",
        "bottom") and dropped_points; else None."""
    @property
    def rounds(self) -> int:
        """Rounds of the iterative optimisation."""
    @property
    def input(self) -> Optional[str]:
        """The path the estimate was made from, or None for an array."""
    @property
    def uncertainty(self) -> Optional[Dict[str, Any]]:
        """The "uncertainty" object of the CLI's JSON where the library computes one."""
    def to_json(self, input: Optional[str] = None) -> str:
        """The JSON line of `straighten estimate --json`, made by the same library code;
        input (default: the path given, or "<array>") is its "input" field."""
    def to_dict(self, input: Optional[str] = None) -> Dict[str, Any]:
        """to_json() as a dict."""

class Corrector:
    """One device (GPU, or lavapipe on the CPU), created once and reused.

    Thread-safe: one Corrector may serve several threads at once, and the interpreter lock is
    released while it works, so threads run images in parallel.
    """

    def __init__(
        self,
        backend: Literal["auto", "vulkan", "gl", "metal", "dx12", "cpu"] = "auto",
        voter: Literal["auto", "gpu", "cpu"] = "auto",
        remap: Literal["auto", "gpu", "cpu"] = "auto",
        gradient: Literal["auto", "gpu", "cpu"] = "auto",
    ) -> None:
        """backend "auto" tries Vulkan/Metal/DX12, then GL (WGPU_BACKEND, when set, chooses, as
        for the CLI); on a Linux machine without a GPU it opens no device and every stage runs
        natively on the CPU, as "cpu" does anywhere; voter is the CLI's --voter, remap its --remap (where the correction runs:
        the kernel on a GPU, natively on a CPU adapter), gradient its --gradient (where the
        Gaussian and the gradient run, likewise). Raises NoAdapter, DeviceError,
        InvalidParameter."""
    @property
    def adapter(self) -> str:
        """The adapter, as `straighten -v` prints it ("none (no device: ...)" without one)."""
    @property
    def is_cpu(self) -> bool:
        """True on a CPU adapter (lavapipe, llvmpipe, WARP), or without a device (backend "cpu",
        or "auto" on a machine without a GPU)."""
    @property
    def native_remap(self) -> bool:
        """True when the correction runs natively on the CPU (remap "auto" on a CPU adapter, or
        "cpu")."""
    @property
    def native_gradient(self) -> bool:
        """True when the Gaussian and the gradient run natively on the CPU (gradient "auto" on a
        CPU adapter, or "cpu")."""
    def estimate(
        self,
        image: ImageLike,
        model: Literal["division", "polynomial"] = "division",
        *,
        canny_high: float = 0.8,
        canny_low: float = 0.7,
        p_min: float = 0.0,
        p_max: float = 3.0,
        max_distance: float = 3.0,
        max_angle: float = 10.0,
        no_centre_opt: bool = False,
        no_center_opt: bool = False,
        max_uncertainty: float | None = None,
        vote_weight: Literal["distance-and-angle", "distance"] = "distance-and-angle",
        rim_margin: float = 8.0,
    ) -> Estimate:
        """Estimate the distortion model of an image; the keywords are the CLI's estimation
        options with their defaults.

        Raises InvalidImage, DecodeError, InvalidParameter, TooSmall, NoLinesFound,
        EstimationFailed, GpuError, DeviceLost."""
    def correct(
        self,
        image: ImageLike,
        model: Union[Model, Estimate],
        framing: Literal["authors", "same", "fit", "fill"] = "authors",
        output_size: Optional[Tuple[int, int]] = None,
        interpolation: Literal["bilinear", "bicubic", "lanczos3", "nearest"] = "bilinear",
    ) -> npt.NDArray[Any]:
        """Correct an image with a model, as `straighten apply`: the result has the input's
        dtype, channels and number of dimensions (a file: its decoded type). output_size is
        (width, height), default the input's.

        Raises InvalidImage, DecodeError, InvalidModel (the model's size differs from the
        image's), NotInvertible, InvalidParameter, TooLarge, GpuError, DeviceLost."""
