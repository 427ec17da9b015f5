//! The category names that are surfaces rather than objects, and the one place that
//! decides which is which (mapping uses it too, so both agree on what a wall is).

/// Category of wall pixels in a segmentation image.
pub const WALL: &str = "wall";
/// Category of floor pixels in a segmentation image.
pub const FLOOR: &str = "floor";

/// What a labelled pixel is, for perception and mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceClass {
    Wall,
    Floor,
    /// Anything else, doors included: an object instance.
    Object,
}

impl SurfaceClass {
    pub fn of(category: &str) -> Self {
        // Scene data may capitalise; a case-insensitive match costs nothing here.
        if category.eq_ignore_ascii_case(WALL) {
            SurfaceClass::Wall
        } else if category.eq_ignore_ascii_case(FLOOR) {
            SurfaceClass::Floor
        } else {
            SurfaceClass::Object
        }
    }
}
