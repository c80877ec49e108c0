//! A binary image mask: which pixels belong to the object.

/// A `width × height` binary mask, row-major.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Mask {
    width: usize,
    height: usize,
    pixels: Vec<bool>,
}

impl Mask {
    /// An empty (all false) mask.
    pub fn new(width: usize, height: usize) -> Self {
        Mask {
            width,
            height,
            pixels: vec![false; width * height],
        }
    }

    /// A mask from row-major pixels; None when the length is not `width × height`.
    pub fn from_pixels(width: usize, height: usize, pixels: Vec<bool>) -> Option<Self> {
        (pixels.len() == width * height).then_some(Mask {
            width,
            height,
            pixels,
        })
    }

    /// Width, px.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, px.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major pixels.
    pub fn pixels(&self) -> &[bool] {
        &self.pixels
    }

    /// Row-major pixels, writable.
    pub fn pixels_mut(&mut self) -> &mut [bool] {
        &mut self.pixels
    }

    /// Whether (u, v) is set; false outside the image.
    pub fn get(&self, u: usize, v: usize) -> bool {
        u < self.width && v < self.height && self.pixels[v * self.width + u]
    }

    /// Set (u, v); ignored outside the image.
    pub fn set(&mut self, u: usize, v: usize, value: bool) {
        if u < self.width && v < self.height {
            self.pixels[v * self.width + u] = value;
        }
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.pixels.iter().filter(|&&p| p).count()
    }

    /// Intersection over union with `other`; None when the sizes differ or both are empty.
    pub fn iou(&self, other: &Mask) -> Option<f64> {
        if self.width != other.width || self.height != other.height {
            return None;
        }
        let (mut intersection, mut union) = (0usize, 0usize);
        for (&a, &b) in self.pixels.iter().zip(&other.pixels) {
            intersection += (a && b) as usize;
            union += (a || b) as usize;
        }
        (union > 0).then(|| intersection as f64 / union as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_half_overlapping_squares() {
        let mut a = Mask::new(10, 10);
        let mut b = Mask::new(10, 10);
        for v in 0..4 {
            for u in 0..4 {
                a.set(u, v, true);
                b.set(u + 2, v, true);
            }
        }
        // 8 shared of 24 in the union.
        assert!((a.iou(&b).expect("same size") - 8.0 / 24.0).abs() < 1e-12);
        assert_eq!(a.iou(&Mask::new(3, 3)), None);
        assert_eq!(Mask::new(2, 2).iou(&Mask::new(2, 2)), None);
        assert!(!a.get(100, 0));
    }
}
