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
"""

from ._straighten import (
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
    "__version__",
    "read_image",
]
