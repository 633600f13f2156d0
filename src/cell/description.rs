//! Cell descriptions: TOML files (`tasks/cells/*.toml`) that say what a cell
//! has. All numbers are SI, and every key says its unit (`max_opening_m`).
//!
//! ```toml
//! name = "Denso VS060 cell"
//!
//! [gripper]
//! max_opening_m = 0.085
//!
//! [[camera]]
//! name = "camera"
//! ```

use crate::check::CellFacts;
use serde::Deserialize;
use std::path::Path;

/// The parallel-jaw gripper.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperDescription {
    /// The widest opening of the fingers (m).
    pub max_opening_m: f64,
}

/// A camera of the cell.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDescription {
    /// The name a task uses (`locate obj1 via NAME`).
    pub name: String,
}

/// What a cell has.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellDescription {
    /// A human name for messages.
    pub name: String,
    /// The gripper.
    pub gripper: GripperDescription,
    /// The cameras.
    #[serde(default, rename = "camera")]
    pub cameras: Vec<CameraDescription>,
}

/// Why a cell description could not be used.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The path tried.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or does not fit the schema.
    #[error("{path} is not a valid cell description: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the TOML parser said.
        message: String,
    },
    /// The description parses but makes no physical sense.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

impl CellDescription {
    /// The built-in simulated cell: the paper's platform (Robotiq 2F-85
    /// gripper opening to 85 mm, one 3D camera named `camera`).
    ///
    /// ```
    /// let cell = sigmatask::cell::CellDescription::builtin();
    /// assert_eq!(cell.cameras[0].name, "camera");
    /// ```
    pub fn builtin() -> CellDescription {
        CellDescription {
            name: "the built-in simulated cell".to_string(),
            gripper: GripperDescription {
                max_opening_m: 0.085,
            },
            cameras: vec![CameraDescription {
                name: "camera".to_string(),
            }],
        }
    }

    /// Parses and validates a description; `path` names it in errors.
    ///
    /// ```
    /// use sigmatask::cell::CellDescription;
    /// let text = "name = \"c\"\n[gripper]\nmax_opening_m = 0.05\n[[camera]]\nname = \"top\"\n";
    /// let cell = CellDescription::from_toml(text, "c.toml").unwrap();
    /// assert_eq!(cell.gripper.max_opening_m, 0.05);
    /// assert!(CellDescription::from_toml("name = 3", "bad.toml").is_err());
    /// ```
    pub fn from_toml(text: &str, path: &str) -> Result<CellDescription, DescriptionError> {
        let cell: CellDescription = toml::from_str(text).map_err(|e| DescriptionError::Parse {
            path: path.to_string(),
            message: e.message().to_string(),
        })?;
        let opening = cell.gripper.max_opening_m;
        if !(opening.is_finite() && opening > 0.0) {
            return Err(DescriptionError::Invalid {
                path: path.to_string(),
                message: format!("gripper.max_opening_m must be positive, found {opening}"),
            });
        }
        let mut seen = std::collections::HashSet::new();
        for camera in &cell.cameras {
            if !seen.insert(camera.name.as_str()) {
                return Err(DescriptionError::Invalid {
                    path: path.to_string(),
                    message: format!("two cameras are named `{}`", camera.name),
                });
            }
        }
        Ok(cell)
    }

    /// Reads and validates a description file.
    pub fn load(path: &Path) -> Result<CellDescription, DescriptionError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Read {
            path: shown.clone(),
            source,
        })?;
        CellDescription::from_toml(&text, &shown)
    }

    /// What the checker needs of this cell.
    pub fn facts(&self) -> CellFacts {
        CellFacts {
            name: self.name.clone(),
            cameras: self.cameras.iter().map(|c| c.name.clone()).collect(),
            gripper_max_opening: self.gripper.max_opening_m,
        }
    }
}
