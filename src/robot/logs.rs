//! Reading logs in a robot file's units: the [`TableSpec`] method that takes a [`Robot`]. It
//! lives here, not in [`crate::io`], so that `io` (tables, formats, outputs) does not import
//! `robot` and the arrows point one way: `robot -> io`.

use super::Robot;
use crate::io::csvlog::TableSpec;
use crate::io::logformat::LogFormat;

impl TableSpec {
    /// Read the log in this format, converting its units to `robot`'s file units.
    pub fn with_format(self, format: &LogFormat, robot: &Robot) -> Self {
        self.with_format_for(format, robot.units, &robot.joint_quantities())
    }
}
