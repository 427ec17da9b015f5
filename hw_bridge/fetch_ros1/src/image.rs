//! `sensor_msgs/Image` buffers to cmar's pixels: RGB from `rgb8`, `bgr8`, `rgba8` and
//! `bgra8`; metric depth from `16UC1` (millimetres, also sent as `mono16`) and `32FC1`
//! (metres). Row padding (`step`) and big-endian data are honoured; an unknown encoding or
//! a buffer that disagrees with its size is an error naming both, never a panic.

/// A borrowed view of an image message's fields.
#[derive(Debug, Clone, Copy)]
pub struct RawImage<'a> {
    pub width: u32,
    pub height: u32,
    pub encoding: &'a str,
    pub is_bigendian: bool,
    pub step: u32,
    pub data: &'a [u8],
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("encoding `{0}` is not supported here (want {1})")]
    Encoding(String, &'static str),
    #[error(
        "a {width} x {height} `{encoding}` image needs a step of at least {min} bytes, got {step}"
    )]
    Step {
        width: u32,
        height: u32,
        encoding: String,
        step: u32,
        min: u64,
    },
    #[error("a {height}-row image with step {step} needs {need} bytes, got {got}")]
    Size {
        height: u32,
        step: u32,
        need: u64,
        got: usize,
    },
    #[error("an empty image ({width} x {height})")]
    Empty { width: u32, height: u32 },
    #[error("depth is {depth_w} x {depth_h} but RGB is {rgb_w} x {rgb_h}, not a whole multiple")]
    Mismatch {
        rgb_w: u32,
        rgb_h: u32,
        depth_w: u32,
        depth_h: u32,
    },
}

impl RawImage<'_> {
    /// Checks the size fields against the buffer and returns the rows.
    fn rows(&self, bytes_per_pixel: u32) -> Result<impl Iterator<Item = &[u8]>, ImageError> {
        if self.width == 0 || self.height == 0 {
            return Err(ImageError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        let row = self.width as u64 * bytes_per_pixel as u64;
        if (self.step as u64) < row {
            return Err(ImageError::Step {
                width: self.width,
                height: self.height,
                encoding: self.encoding.to_string(),
                step: self.step,
                min: row,
            });
        }
        let need = self.step as u64 * self.height as u64;
        if (self.data.len() as u64) < need {
            return Err(ImageError::Size {
                height: self.height,
                step: self.step,
                need,
                got: self.data.len(),
            });
        }
        let (step, row) = (self.step as usize, row as usize);
        Ok(self
            .data
            .chunks_exact(step)
            .take(self.height as usize)
            .map(move |r| &r[..row]))
    }
}

/// Packed 8-bit RGB, row-major, `3 * width * height` bytes.
pub fn rgb(image: &RawImage<'_>) -> Result<Vec<u8>, ImageError> {
    // (bytes per pixel, index of red, green and blue)
    let (bpp, order) = match image.encoding {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        other => {
            return Err(ImageError::Encoding(
                other.to_string(),
                "rgb8, bgr8, rgba8 or bgra8",
            ))
        }
    };
    // Sizes are checked against the buffer before anything is allocated.
    let rows = image.rows(bpp)?;
    let mut out = Vec::with_capacity(3 * image.width as usize * image.height as usize);
    for row in rows {
        if order == [0, 1, 2] && bpp == 3 {
            out.extend_from_slice(row);
            continue;
        }
        for px in row.chunks_exact(bpp as usize) {
            out.extend_from_slice(&[px[order[0]], px[order[1]], px[order[2]]]);
        }
    }
    Ok(out)
}

/// Metric depth along the optical axis, row-major; 0 where the sensor has no reading
/// (0 mm, NaN, infinities or negative values), as cmar's camera frames write it.
pub fn depth_m(image: &RawImage<'_>) -> Result<Vec<f32>, ImageError> {
    let bpp = match image.encoding {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        other => return Err(ImageError::Encoding(other.to_string(), "16UC1 or 32FC1")),
    };
    // Sizes are checked against the buffer before anything is allocated.
    let rows = image.rows(bpp)?;
    let mut out = Vec::with_capacity(image.width as usize * image.height as usize);
    match bpp {
        2 => {
            for row in rows {
                out.extend(row.chunks_exact(2).map(|b| {
                    let mm = if image.is_bigendian {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    mm as f32 * 1e-3
                }));
            }
        }
        _ => {
            for row in rows {
                out.extend(row.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let m = if image.is_bigendian {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if m.is_finite() && m > 0.0 {
                        m
                    } else {
                        0.0
                    }
                }));
            }
        }
    }
    Ok(out)
}

/// Box-filters packed RGB of `w x h` by an integer `factor` in both axes.
pub fn downsample_rgb(rgb: &[u8], w: u32, h: u32, factor: u32) -> Vec<u8> {
    if factor <= 1 {
        return rgb.to_vec();
    }
    let (ow, oh, f) = (w / factor, h / factor, factor as usize);
    let mut out = Vec::with_capacity(3 * (ow * oh) as usize);
    for oy in 0..oh as usize {
        for ox in 0..ow as usize {
            let mut sum = [0u32; 3];
            for dy in 0..f {
                let row = (oy * f + dy) * w as usize;
                for dx in 0..f {
                    let i = 3 * (row + ox * f + dx);
                    for c in 0..3 {
                        sum[c] += rgb[i + c] as u32;
                    }
                }
            }
            let n = (f * f) as u32;
            out.extend(sum.iter().map(|s| ((s + n / 2) / n) as u8));
        }
    }
    out
}

/// The factor that takes RGB of `rgb` size down to depth of `depth` size, when whole.
pub fn scale_factor(rgb: (u32, u32), depth: (u32, u32)) -> Result<u32, ImageError> {
    let mismatch = ImageError::Mismatch {
        rgb_w: rgb.0,
        rgb_h: rgb.1,
        depth_w: depth.0,
        depth_h: depth.1,
    };
    if depth.0 == 0 || depth.1 == 0 || !rgb.0.is_multiple_of(depth.0) {
        return Err(mismatch);
    }
    let f = rgb.0 / depth.0;
    if f == 0 || rgb.1 != depth.1 * f {
        return Err(mismatch);
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img<'a>(w: u32, h: u32, enc: &'a str, step: u32, data: &'a [u8]) -> RawImage<'a> {
        RawImage {
            width: w,
            height: h,
            encoding: enc,
            is_bigendian: false,
            step,
            data,
        }
    }

    #[test]
    fn rgb_and_bgr_give_the_same_pixels() {
        // 2 x 1: red, then blue; bgr8 stores them backwards per pixel.
        let rgb8 = [255, 0, 0, 0, 0, 255];
        let bgr8 = [0, 0, 255, 255, 0, 0];
        assert_eq!(rgb(&img(2, 1, "rgb8", 6, &rgb8)).unwrap(), rgb8);
        assert_eq!(rgb(&img(2, 1, "bgr8", 6, &bgr8)).unwrap(), rgb8);
        let bgra8 = [0, 0, 255, 9, 255, 0, 0, 9];
        assert_eq!(rgb(&img(2, 1, "bgra8", 8, &bgra8)).unwrap(), rgb8);
    }

    #[test]
    fn row_padding_is_skipped() {
        // 1 x 2 rgb8 with a step of 4: one padding byte per row.
        let data = [1, 2, 3, 99, 4, 5, 6, 99];
        assert_eq!(
            rgb(&img(1, 2, "rgb8", 4, &data)).unwrap(),
            [1, 2, 3, 4, 5, 6]
        );
    }

    #[test]
    fn depth_in_millimetres_and_metres() {
        let mm: Vec<u8> = [0u16, 1500, 65535]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let d = depth_m(&img(3, 1, "16UC1", 6, &mm)).unwrap();
        assert_eq!(d[0], 0.0);
        assert!((d[1] - 1.5).abs() < 1e-6);
        assert!((d[2] - 65.535).abs() < 1e-3);
        let be: Vec<u8> = 1500u16.to_be_bytes().to_vec();
        let mut raw = img(1, 1, "16UC1", 2, &be);
        raw.is_bigendian = true;
        assert!((depth_m(&raw).unwrap()[0] - 1.5).abs() < 1e-6);
        let m: Vec<u8> = [2.25f32, f32::NAN, -1.0, f32::INFINITY]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(
            depth_m(&img(4, 1, "32FC1", 16, &m)).unwrap(),
            [2.25, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn wrong_sizes_and_encodings_are_errors() {
        let e = rgb(&img(2, 2, "rgb8", 6, &[0; 11])).unwrap_err();
        assert!(
            matches!(
                e,
                ImageError::Size {
                    need: 12,
                    got: 11,
                    ..
                }
            ),
            "{e}"
        );
        let e = rgb(&img(2, 2, "rgb8", 5, &[0; 12])).unwrap_err();
        assert!(matches!(e, ImageError::Step { min: 6, .. }), "{e}");
        let e = rgb(&img(2, 2, "yuv422", 4, &[0; 8])).unwrap_err();
        assert!(e.to_string().contains("yuv422"), "{e}");
        let e = depth_m(&img(2, 2, "rgb8", 6, &[0; 12])).unwrap_err();
        assert!(e.to_string().contains("16UC1 or 32FC1"), "{e}");
        let e = depth_m(&img(0, 2, "32FC1", 0, &[])).unwrap_err();
        assert!(matches!(e, ImageError::Empty { .. }));
        // A huge claimed size with a tiny buffer is refused before anything is allocated
        // beyond the claimed output.
        let e = depth_m(&img(1 << 30, 1 << 30, "32FC1", u32::MAX, &[0; 4]));
        assert!(e.is_err());
    }

    #[test]
    fn downsampling_averages_blocks() {
        // 2 x 2 -> 1 x 1.
        let rgb = [0, 0, 0, 10, 20, 30, 20, 40, 60, 30, 60, 90];
        assert_eq!(downsample_rgb(&rgb, 2, 2, 2), [15, 30, 45]);
        assert_eq!(scale_factor((640, 480), (160, 120)).unwrap(), 4);
        assert_eq!(scale_factor((640, 480), (640, 480)).unwrap(), 1);
        assert!(scale_factor((640, 480), (160, 100)).is_err());
    }
}
