"""straighten: automatic lens distortion estimation and correction from straight lines.

Bindings of the Rust library (IPOL 2016.130, two-parameter division or polynomial model) running
on the GPU with wgpu, or on the CPU with Mesa's lavapipe. numpy arrays in and out; the results
are those of the ``straighten`` command line::

    import straighten

    corrector = straighten.Corrector()               # one device, reused
    image = straighten.read_image("building.png")    # or any H x W (x 3 or 4) numpy array
    estimate = corrector.estimate(image)              # the CLI's options as keywords
    print(estimate.model, estimate.to_json())
    corrected = corrector.correct(image, estimate.model)

A ``Corrector`` is thread-safe: the interpreter lock is released while it works, so threads can
run images in parallel on one instance. Every error is a subclass of ``straighten.Error``.
Importing the package sets XDG_RUNTIME_DIR to a private directory when it is unset or invalid,
as the CLI does, so that Mesa's software drivers do not complain.
"""

import atexit as _atexit
import os as _os
import shutil as _shutil
import tempfile as _tempfile


def _quiet_mesa_runtime_dir():
    """Mesa's software drivers print "error: XDG_RUNTIME_DIR is invalid or not set" when the
    variable is missing (typical on servers and in containers). It is harmless; as the CLI does,
    give them a private directory for the life of the process."""
    d = _os.environ.get("XDG_RUNTIME_DIR")
    if d and _os.path.isdir(d):
        return
    tmp = _tempfile.mkdtemp(prefix="straighten-runtime-")
    _os.environ["XDG_RUNTIME_DIR"] = tmp
    _atexit.register(_shutil.rmtree, tmp, True)


_quiet_mesa_runtime_dir()

from ._straighten import (  # noqa: E402 (after the environment is set for the drivers)
    Corrector,
    DecodeError,
    DeviceError,
    DeviceLost,
    Error,
    Estimate,
    EstimationFailed,
    FileError,
    GpuError,
    InvalidImage,
    InvalidModel,
    InvalidParameter,
    Model,
    NoAdapter,
    NoLinesFound,
    NotInvertible,
    TooLarge,
    TooSmall,
    Unreliable,
    __version__,
    read_image,
)

__all__ = [
    "Corrector",
    "DecodeError",
    "DeviceError",
    "DeviceLost",
    "Error",
    "Estimate",
    "EstimationFailed",
    "FileError",
    "GpuError",
    "InvalidImage",
    "InvalidModel",
    "InvalidParameter",
    "Model",
    "NoAdapter",
    "NoLinesFound",
    "NotInvertible",
    "TooLarge",
    "TooSmall",
    "Unreliable",
    "__version__",
    "read_image",
]
