//! Images in and out: numpy arrays (H×W grey, H×W×2 grey and alpha, H×W×3 RGB, H×W×4 RGBA;
//! uint8, uint16 or float32) and files (decoded as the CLI decodes them) to the library's
//! `DynamicImage`, and back.

use std::path::PathBuf;

use image::{DynamicImage, ImageBuffer};
use numpy::ndarray::{Array, IxDyn};
use numpy::{dtype, Element, IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors;

/// The element type of an array.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    /// `uint8`.
    U8,
    /// `uint16`.
    U16,
    /// `float32`, values in [0, 1].
    F32,
}

/// How an array input was laid out, so that the output has the same dtype, channels and shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// 2 for H×W, 3 for H×W×C.
    pub ndim: usize,
    /// 1 to 4.
    pub channels: usize,
    /// The element type.
    pub dtype: Dtype,
}

/// An image argument, taken from Python while attached, decoded later while detached.
pub enum Source {
    /// A file: decoded as `straighten::io::decode_file` (the CLI's reader).
    Path(PathBuf),
    /// A copy of an array's pixels.
    Array(DynamicImage, Layout),
}

impl Source {
    /// Read the Python argument: a numpy array or a path (`str` or `os.PathLike`).
    pub fn from_py(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
        if let Ok(arr) = obj.cast::<PyUntypedArray>() {
            let (img, layout) = from_array(arr)?;
            return Ok(Source::Array(img, layout));
        }
        if let Ok(p) = obj.extract::<PathBuf>() {
            return Ok(Source::Path(p));
        }
        let ty = obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
        Err(errors::image(format!("expected a numpy array or a path, got {ty} (convert images with numpy.asarray)")))
    }

    /// The file name for messages and for the JSON's `input`, as the CLI prints it.
    pub fn name(&self) -> Option<String> {
        match self {
            Source::Path(p) => Some(p.display().to_string()),
            Source::Array(..) => None,
        }
    }

    /// The pixels (decoding the file; call while detached) and, for an array, its layout.
    pub fn decode(self) -> PyResult<(DynamicImage, Option<Layout>)> {
        match self {
            Source::Array(img, layout) => Ok((img, Some(layout))),
            Source::Path(p) => {
                let d = straighten::io::decode_file(&p).map_err(|e| errors::prefixed(Some(&p.display().to_string()), e))?;
                Ok((d.image, None))
            }
        }
    }
}

fn contiguous_copy<T: Element + Copy>(arr: &Bound<'_, PyUntypedArray>) -> PyResult<Vec<T>> {
    let typed = arr.cast::<PyArrayDyn<T>>().map_err(|e| errors::image(e.to_string()))?;
    let ro = typed.try_readonly().map_err(|e| errors::image(format!("the array cannot be read ({e})")))?;
    let slice = ro.as_slice().map_err(|_| errors::image("the array is not C-contiguous: pass numpy.ascontiguousarray(image)"))?;
    Ok(slice.to_vec())
}

fn buffer<P: image::Pixel>(w: u32, h: u32, data: Vec<P::Subpixel>) -> PyResult<ImageBuffer<P, Vec<P::Subpixel>>> {
    ImageBuffer::from_raw(w, h, data).ok_or_else(|| errors::image("the array's size does not match its shape"))
}

/// Copy an array into an image of the same type. Grey float32 becomes RGB (and grey and alpha
/// RGBA) with equal colour channels, the library having no grey float images.
fn from_array(arr: &Bound<'_, PyUntypedArray>) -> PyResult<(DynamicImage, Layout)> {
    let py = arr.py();
    let shape = arr.shape().to_vec();
    let ndim = shape.len();
    let channels = match (ndim, shape.get(2)) {
        (2, _) => 1,
        (3, Some(&c)) if (1..=4).contains(&c) => c,
        _ => return Err(errors::image(format!("expected an H x W (grey), H x W x 3 (RGB) or H x W x 4 (RGBA) array, got shape {shape:?}"))),
    };
    let (h, w) = (shape[0], shape[1]);
    if h == 0 || w == 0 {
        return Err(errors::image(format!("the array is empty (shape {shape:?})")));
    }
    let (Ok(w32), Ok(h32)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(errors::image(format!("the array is too large (shape {shape:?})")));
    };
    // The library's bound, before the array is copied.
    straighten::limits::check_pixels(w as u64, h as u64).map_err(errors::to_py)?;
    let dt = arr.dtype();
    let dtype_of = if dt.is_equiv_to(&dtype::<u8>(py)) {
        Dtype::U8
    } else if dt.is_equiv_to(&dtype::<u16>(py)) {
        Dtype::U16
    } else if dt.is_equiv_to(&dtype::<f32>(py)) {
        Dtype::F32
    } else {
        let name = dt.str().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
        return Err(errors::image(format!("unsupported dtype {name}: use uint8, uint16 or float32 (values in [0, 1]) in native byte order")));
    };
    if !arr.is_c_contiguous() {
        return Err(errors::image("the array is not C-contiguous: pass numpy.ascontiguousarray(image)"));
    }
    let layout = Layout { ndim, channels, dtype: dtype_of };
    let img = match dtype_of {
        Dtype::U8 => {
            let v = contiguous_copy::<u8>(arr)?;
            match channels {
                1 => DynamicImage::ImageLuma8(buffer(w32, h32, v)?),
                2 => DynamicImage::ImageLumaA8(buffer(w32, h32, v)?),
                3 => DynamicImage::ImageRgb8(buffer(w32, h32, v)?),
                _ => DynamicImage::ImageRgba8(buffer(w32, h32, v)?),
            }
        }
        Dtype::U16 => {
            let v = contiguous_copy::<u16>(arr)?;
            match channels {
                1 => DynamicImage::ImageLuma16(buffer(w32, h32, v)?),
                2 => DynamicImage::ImageLumaA16(buffer(w32, h32, v)?),
                3 => DynamicImage::ImageRgb16(buffer(w32, h32, v)?),
                _ => DynamicImage::ImageRgba16(buffer(w32, h32, v)?),
            }
        }
        Dtype::F32 => {
            let v = contiguous_copy::<f32>(arr)?;
            if v.iter().any(|x| !x.is_finite()) {
                return Err(errors::image("the float32 array holds NaN or infinite values"));
            }
            match channels {
                1 => DynamicImage::ImageRgb32F(buffer(w32, h32, v.iter().flat_map(|&g| [g, g, g]).collect())?),
                2 => DynamicImage::ImageRgba32F(buffer(w32, h32, v.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0], p[1]]).collect())?),
                3 => DynamicImage::ImageRgb32F(buffer(w32, h32, v)?),
                _ => DynamicImage::ImageRgba32F(buffer(w32, h32, v)?),
            }
        }
    };
    Ok((img, layout))
}

fn array<'py, T: Element>(py: Python<'py>, shape: Vec<usize>, data: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    let a = Array::from_shape_vec(IxDyn(&shape), data).map_err(|e| errors::Error::new_err(format!("internal error in straighten (please report): {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// An image as a numpy array: with `layout`, of the array it was made from (the same dtype,
/// channels and number of dimensions); without, of the image's own type (a decoded file).
pub fn to_array<'py>(py: Python<'py>, img: DynamicImage, layout: Option<Layout>) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let shape = |c: usize, ndim: usize| if ndim == 2 { vec![h, w] } else { vec![h, w, c] };
    if let Some(l) = layout {
        if l.dtype == Dtype::F32 && l.channels <= 2 {
            // Back from the RGB(A) made for a grey float array: its first (and alpha) channel,
            // taken without an intermediate copy, into a buffer whose allocation may fail softly.
            let (raw, stride, take): (&[f32], usize, &[usize]) = match (&img, l.channels) {
                (DynamicImage::ImageRgb32F(b), 1) => (b.as_raw(), 3, &[0]),
                (DynamicImage::ImageRgba32F(b), 1) => (b.as_raw(), 4, &[0]),
                (DynamicImage::ImageRgba32F(b), _) => (b.as_raw(), 4, &[0, 3]),
                _ => return to_array(py, DynamicImage::ImageRgba32F(img.to_rgba32f()), Some(l)),
            };
            let mut v = straighten::limits::try_filled("the corrected array", w * h * take.len(), 0.0f32).map_err(errors::to_py)?;
            for (o, p) in v.chunks_exact_mut(take.len()).zip(raw.chunks_exact(stride)) {
                for (k, &c) in take.iter().enumerate() {
                    o[k] = p[c];
                }
            }
            return array(py, shape(l.channels, l.ndim), v);
        }
        let ndim = l.ndim;
        return match img {
            DynamicImage::ImageLuma8(b) => array(py, shape(1, ndim), b.into_raw()),
            DynamicImage::ImageLuma16(b) => array(py, shape(1, ndim), b.into_raw()),
            other => to_array(py, other, None),
        };
    }
    match img {
        DynamicImage::ImageLuma8(b) => array(py, shape(1, 2), b.into_raw()),
        DynamicImage::ImageLumaA8(b) => array(py, shape(2, 3), b.into_raw()),
        DynamicImage::ImageRgb8(b) => array(py, shape(3, 3), b.into_raw()),
        DynamicImage::ImageRgba8(b) => array(py, shape(4, 3), b.into_raw()),
        DynamicImage::ImageLuma16(b) => array(py, shape(1, 2), b.into_raw()),
        DynamicImage::ImageLumaA16(b) => array(py, shape(2, 3), b.into_raw()),
        DynamicImage::ImageRgb16(b) => array(py, shape(3, 3), b.into_raw()),
        DynamicImage::ImageRgba16(b) => array(py, shape(4, 3), b.into_raw()),
        DynamicImage::ImageRgb32F(b) => array(py, shape(3, 3), b.into_raw()),
        other => array(py, shape(4, 3), other.to_rgba32f().into_raw()),
    }
}
