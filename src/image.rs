//! An image buffer laid out as sensor_msgs/Image carries it (pixels, row stride in bytes),
//! borrowed or owned, with checks that its header and data add up.

/// Largest image side accepted [px].
pub const MAX_SIDE: u32 = crate::camera::MAX_IMAGE_SIDE;

/// What is wrong with an image buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The `encoding` string is not one of [`Encoding`].
    #[error(
        "unsupported encoding {encoding:?} (supported: mono8, mono16, rgb8, bgr8, rgba8, bgra8)"
    )]
    UnsupportedEncoding {
        /// The encoding string, cut to its first 64 characters.
        encoding: String,
    },
    /// The width or the height is 0.
    #[error("image size {width} x {height} px is empty")]
    ZeroSize {
        /// Image width [px].
        width: u32,
        /// Image height [px].
        height: u32,
    },
    /// The width or the height is above [`MAX_SIDE`].
    #[error("image size {width} x {height} px exceeds {max} px per side")]
    TooLarge {
        /// Image width [px].
        width: u32,
        /// Image height [px].
        height: u32,
        /// Largest side accepted ([`MAX_SIDE`]) [px].
        max: u32,
    },
    /// `is_bigendian` is neither 0 nor 1.
    #[error("is_bigendian must be 0 or 1, got {value}")]
    BadEndianFlag {
        /// The flag as given.
        value: u8,
    },
    /// A row of `step` bytes cannot hold `width` pixels of the encoding.
    #[error(
        "row step {step} bytes is smaller than width {width} x {bytes_per_pixel} bytes per pixel"
    )]
    StepTooSmall {
        /// Row length [bytes].
        step: u32,
        /// Image width [px].
        width: u32,
        /// Bytes per pixel of the encoding.
        bytes_per_pixel: u32,
    },
    /// The data is not exactly `step * height` bytes long.
    #[error("data has {len} bytes but step {step} x height {height} = {expected}")]
    DataLength {
        /// Length of the data [bytes].
        len: usize,
        /// Row length [bytes].
        step: u32,
        /// Image height [px].
        height: u32,
        /// `step * height` [bytes].
        expected: u64,
    },
}

/// Pixel encodings the extractor reads (the names of sensor_msgs/image_encodings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `mono8`: one 8-bit grey level per pixel.
    Mono8,
    /// `mono16`: one 16-bit grey level per pixel, byte order given by `is_bigendian`.
    Mono16,
    /// `rgb8`: 8-bit red, green and blue, in that order.
    Rgb8,
    /// `bgr8`: 8-bit blue, green and red, in that order.
    Bgr8,
    /// `rgba8`: 8-bit red, green, blue and alpha, in that order.
    Rgba8,
    /// `bgra8`: 8-bit blue, green, red and alpha, in that order.
    Bgra8,
}

impl Encoding {
    /// The encoding of a sensor_msgs/Image `encoding` string.
    pub fn parse(name: &str) -> Result<Self, ImageError> {
        Ok(match name {
            "mono8" => Self::Mono8,
            "mono16" => Self::Mono16,
            "rgb8" => Self::Rgb8,
            "bgr8" => Self::Bgr8,
            "rgba8" => Self::Rgba8,
            "bgra8" => Self::Bgra8,
            _ => {
                return Err(ImageError::UnsupportedEncoding {
                    encoding: name.chars().take(64).collect(),
                })
            }
        })
    }

    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            Self::Mono8 => 1,
            Self::Mono16 => 2,
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
        }
    }
}

/// A borrowed sensor_msgs/Image: `data` holds `height` rows of `step` bytes each.
///
/// ```
/// use edge_servo::image::{Encoding, ImageView};
/// let data = [0u8; 4 * 3];
/// let img = ImageView { width: 4, height: 3, encoding: "mono8", is_bigendian: 0, step: 4, data: &data };
/// assert_eq!(img.validate(), Ok(Encoding::Mono8));
/// let short = ImageView { data: &data[..11], ..img };
/// assert!(short.validate().is_err());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    /// Image width [px].
    pub width: u32,
    /// Image height [px].
    pub height: u32,
    /// Pixel encoding as a sensor_msgs/image_encodings name, e.g. `mono8`.
    pub encoding: &'a str,
    /// 1 if multi-byte pixel values are big-endian, 0 if little-endian.
    pub is_bigendian: u8,
    /// Row length [bytes].
    pub step: u32,
    /// Pixel data, `height` rows of `step` bytes.
    pub data: &'a [u8],
}

impl<'a> ImageView<'a> {
    /// A tightly packed mono8 image.
    pub fn mono8(width: u32, height: u32, data: &'a [u8]) -> Self {
        Self {
            width,
            height,
            encoding: "mono8",
            is_bigendian: 0,
            step: width,
            data,
        }
    }

    /// Checks the header against the data; returns the encoding.
    pub fn validate(&self) -> Result<Encoding, ImageError> {
        let encoding = Encoding::parse(self.encoding)?;
        let (width, height) = (self.width, self.height);
        if width == 0 || height == 0 {
            return Err(ImageError::ZeroSize { width, height });
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(ImageError::TooLarge {
                width,
                height,
                max: MAX_SIDE,
            });
        }
        if self.is_bigendian > 1 {
            return Err(ImageError::BadEndianFlag {
                value: self.is_bigendian,
            });
        }
        let bytes_per_pixel = encoding.bytes_per_pixel();
        if u64::from(self.step) < u64::from(width) * u64::from(bytes_per_pixel) {
            return Err(ImageError::StepTooSmall {
                step: self.step,
                width,
                bytes_per_pixel,
            });
        }
        let expected = u64::from(self.step) * u64::from(height);
        if self.data.len() as u64 != expected {
            return Err(ImageError::DataLength {
                len: self.data.len(),
                step: self.step,
                height,
                expected,
            });
        }
        Ok(encoding)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bad_header_is_named() {
        let data = vec![0u8; 64 * 10];
        let ok = ImageView {
            width: 16,
            height: 10,
            encoding: "rgba8",
            is_bigendian: 0,
            step: 64,
            data: &data,
        };
        assert_eq!(ok.validate(), Ok(Encoding::Rgba8));
        let check = |img: ImageView| img.validate().unwrap_err();
        assert!(matches!(
            check(ImageView {
                encoding: "yuv422",
                ..ok
            }),
            ImageError::UnsupportedEncoding { .. }
        ));
        assert!(matches!(
            check(ImageView { encoding: "", ..ok }),
            ImageError::UnsupportedEncoding { .. }
        ));
        assert!(matches!(
            check(ImageView { width: 0, ..ok }),
            ImageError::ZeroSize { .. }
        ));
        assert!(matches!(
            check(ImageView { height: 0, ..ok }),
            ImageError::ZeroSize { .. }
        ));
        assert!(matches!(
            check(ImageView {
                height: 100_000,
                ..ok
            }),
            ImageError::TooLarge { .. }
        ));
        assert!(matches!(
            check(ImageView {
                is_bigendian: 7,
                ..ok
            }),
            ImageError::BadEndianFlag { value: 7 }
        ));
        let e = check(ImageView { step: 63, ..ok });
        assert_eq!(
            e,
            ImageError::StepTooSmall {
                step: 63,
                width: 16,
                bytes_per_pixel: 4
            }
        );
        assert!(e.to_string().contains("63"));
        assert!(matches!(
            check(ImageView {
                data: &data[1..],
                ..ok
            }),
            ImageError::DataLength {
                len: 639,
                expected: 640,
                ..
            }
        ));
        // u32 overflow of step * height does not wrap.
        assert!(matches!(
            check(ImageView {
                step: u32::MAX,
                height: 2,
                width: 1,
                ..ok
            }),
            ImageError::DataLength { .. }
        ));
        // Padding at the end of rows is fine.
        let padded = vec![0u8; 20 * 10];
        let img = ImageView::mono8(16, 10, &padded);
        assert!(ImageView { step: 20, ..img }.validate().is_ok());
    }
}

/// An owned image buffer: what [`ImageView`] borrows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedImage {
    /// Image width [px].
    pub width: u32,
    /// Image height [px].
    pub height: u32,
    /// Pixel encoding as a sensor_msgs/image_encodings name, e.g. `mono8`.
    pub encoding: String,
    /// 1 if multi-byte pixel values are big-endian, 0 if little-endian.
    pub is_bigendian: u8,
    /// Row length [bytes].
    pub step: u32,
    /// Pixel data, `height` rows of `step` bytes.
    pub data: Vec<u8>,
}

impl OwnedImage {
    /// A tightly packed mono8 image.
    pub fn mono8(width: u32, height: u32, data: Vec<u8>) -> Self {
        OwnedImage {
            width,
            height,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: width,
            data,
        }
    }

    /// The image, borrowed.
    pub fn view(&self) -> ImageView<'_> {
        ImageView {
            width: self.width,
            height: self.height,
            encoding: &self.encoding,
            is_bigendian: self.is_bigendian,
            step: self.step,
            data: &self.data,
        }
    }
}
