use super::{BitMask, MaskScore, PixelBox, RasterError};

/// An observed silhouette with the bounding box and area that every comparison needs,
/// computed once when the scene is loaded rather than per evaluation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObservedMask {
    mask: BitMask,
    bbox: PixelBox,
    area: u64,
}

impl ObservedMask {
    /// Wraps `mask`, measuring its bounding box and pixel count.
    pub fn new(mask: BitMask) -> ObservedMask {
        let bbox = mask.bounding_box();
        let area = mask.count_ones();
        ObservedMask { mask, bbox, area }
    }

    /// The mask.
    pub fn mask(&self) -> &BitMask {
        &self.mask
    }

    /// Smallest box holding every set pixel.
    pub fn bbox(&self) -> PixelBox {
        self.bbox
    }

    /// Number of set pixels.
    pub fn area(&self) -> u64 {
        self.area
    }

    /// Compares a simulated silhouette with this one, reading only the union of the two boxes.
    /// `simulated_box` must hold every set pixel of `simulated` (as the box returned by the
    /// rasteriser does); pixels outside it would be missed.
    pub fn score(
        &self,
        simulated: &BitMask,
        simulated_box: &PixelBox,
    ) -> Result<MaskScore, RasterError> {
        MaskScore::within(simulated, &self.mask, &simulated_box.union(&self.bbox))
    }

    /// The mask, giving up the cached measurements.
    pub fn into_mask(self) -> BitMask {
        self.mask
    }
}

impl From<BitMask> for ObservedMask {
    fn from(mask: BitMask) -> Self {
        ObservedMask::new(mask)
    }
}
