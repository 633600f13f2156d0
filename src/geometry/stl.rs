//! STL, binary and ASCII, read into a triangle soup in the file's units.
//!
//! STL has no units and no shared vertices: each facet lists its three
//! corners. The reader takes the format from the bytes, not from the first
//! word (binary files often begin with `solid` too): a file is binary when
//! its length is exactly `84 + 50 n` for the facet count `n` in its header,
//! ASCII when it begins with `solid` otherwise. Facet normals are ignored:
//! the corners' order defines the orientation, as every CAD exporter writes
//! it, and the mesh check reports a file whose orders disagree.

use nalgebra::Vector3;
use std::fmt;

/// A facet's three corners, in the file's units.
pub type Facet = [Vector3<f64>; 3];

/// Why a file is not an STL this reader can take.
#[derive(Debug, Clone, PartialEq)]
pub enum StlError {
    /// The file is empty.
    Empty,
    /// A binary file whose length disagrees with its facet count.
    Truncated {
        /// Facets the header announces.
        announced: u64,
        /// Bytes the file has.
        bytes: u64,
    },
    /// An ASCII file that does not follow the grammar.
    Ascii {
        /// 1-based line.
        line: usize,
        /// What was expected there.
        message: String,
    },
    /// No facet at all.
    NoFacets,
    /// A corner that is not a finite number.
    NotFinite {
        /// 0-based facet index.
        facet: usize,
    },
}

impl fmt::Display for StlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "the file is empty"),
            Self::Truncated { announced, bytes } => write!(
                f,
                "as binary STL it would have {announced} facets ({} bytes) but it has {bytes} bytes, and as ASCII STL it does not begin with `solid`",
                84 + 50 * announced
            ),
            Self::Ascii { line, message } => write!(f, "ASCII STL, line {line}: {message}"),
            Self::NoFacets => write!(f, "the file has no facets"),
            Self::NotFinite { facet } => {
                write!(f, "facet {facet} has a corner that is not a finite number")
            }
        }
    }
}

impl std::error::Error for StlError {}

/// The facets of an STL file, binary or ASCII.
pub fn parse(bytes: &[u8]) -> Result<Vec<Facet>, StlError> {
    if bytes.is_empty() {
        return Err(StlError::Empty);
    }
    let facets = if let Some(count) = binary_count(bytes) {
        binary(bytes, count)
    } else if starts_with_solid(bytes) {
        ascii(bytes)?
    } else {
        let announced = if bytes.len() >= 84 {
            u64::from(u32::from_le_bytes([
                bytes[80], bytes[81], bytes[82], bytes[83],
            ]))
        } else {
            0
        };
        return Err(StlError::Truncated {
            announced,
            bytes: bytes.len() as u64,
        });
    };
    if facets.is_empty() {
        return Err(StlError::NoFacets);
    }
    if let Some(facet) = facets
        .iter()
        .position(|f| f.iter().any(|v| !v.iter().all(|c| c.is_finite())))
    {
        return Err(StlError::NotFinite { facet });
    }
    Ok(facets)
}

fn binary_count(bytes: &[u8]) -> Option<usize> {
    if bytes.len() < 84 {
        return None;
    }
    let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    (count.checked_mul(50)?.checked_add(84)? == bytes.len()).then_some(count)
}

fn starts_with_solid(bytes: &[u8]) -> bool {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    bytes[start..].starts_with(b"solid")
}

fn binary(bytes: &[u8], count: usize) -> Vec<Facet> {
    let float = |at: usize| {
        f64::from(f32::from_le_bytes([
            bytes[at],
            bytes[at + 1],
            bytes[at + 2],
            bytes[at + 3],
        ]))
    };
    (0..count)
        .map(|i| {
            // 12 bytes of normal, then the three corners.
            let base = 84 + 50 * i + 12;
            let corner = |k: usize| {
                let at = base + 12 * k;
                Vector3::new(float(at), float(at + 4), float(at + 8))
            };
            [corner(0), corner(1), corner(2)]
        })
        .collect()
}

fn ascii(bytes: &[u8]) -> Result<Vec<Facet>, StlError> {
    let text = String::from_utf8_lossy(bytes);
    let mut facets = Vec::new();
    let mut corners: Vec<Vector3<f64>> = Vec::with_capacity(3);
    let mut in_facet = false;
    let mut last_line = 0;
    for (index, line) in text.lines().enumerate() {
        let number = index + 1;
        last_line = number;
        let mut words = line.split_whitespace();
        let Some(first) = words.next() else { continue };
        let error = |message: &str| StlError::Ascii {
            line: number,
            message: message.to_string(),
        };
        match first {
            "solid" | "endsolid" | "outer" | "endloop" => {}
            "facet" => {
                if in_facet {
                    return Err(error("`facet` inside a facet: `endfacet` expected first"));
                }
                in_facet = true;
                corners.clear();
            }
            "vertex" => {
                if !in_facet {
                    return Err(error("`vertex` outside a facet"));
                }
                let mut c = [0.0; 3];
                for value in &mut c {
                    *value = words
                        .next()
                        .and_then(|w| w.parse::<f64>().ok())
                        .ok_or_else(|| error("`vertex` needs three numbers"))?;
                }
                if corners.len() == 3 {
                    return Err(error("a facet has more than three vertices"));
                }
                corners.push(Vector3::new(c[0], c[1], c[2]));
            }
            "endfacet" => {
                if corners.len() != 3 {
                    return Err(error(&format!(
                        "a facet has {} vertices, not 3",
                        corners.len()
                    )));
                }
                facets.push([corners[0], corners[1], corners[2]]);
                in_facet = false;
            }
            other => {
                return Err(error(&format!("unexpected `{other}`")));
            }
        }
    }
    if in_facet {
        return Err(StlError::Ascii {
            line: last_line,
            message: "the file ends inside a facet".to_string(),
        });
    }
    Ok(facets)
}

/// A box of half-extents `half` about the origin as twelve facets, wound
/// outward: the box written as a mesh, for tests and tools.
pub fn box_facets(half: &Vector3<f64>) -> Vec<Facet> {
    let mut facets = Vec::with_capacity(12);
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [1.0, -1.0] {
            let corner = |a: f64, b: f64| {
                let mut p = Vector3::zeros();
                p[axis] = sign * half[axis];
                p[u] = a * half[u];
                p[v] = b * half[v];
                p
            };
            // Counter-clockwise about the outward normal: `u × v` is `axis`.
            let mut quad = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            if sign < 0.0 {
                quad.reverse();
            }
            let [a, b, c, d] = quad;
            facets.push([a, b, c]);
            facets.push([a, c, d]);
        }
    }
    facets
}

/// Each facet split in four at its edges' midpoints, `times` times: the
/// same solid with 4^`times` as many facets, its faces made of many
/// coplanar triangles as a CAD export's are.
pub fn subdivided(facets: &[Facet], times: usize) -> Vec<Facet> {
    let mut out = facets.to_vec();
    for _ in 0..times {
        out = out
            .iter()
            .flat_map(|[a, b, c]| {
                let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
                [[*a, ab, ca], [ab, *b, bc], [ca, bc, *c], [ab, bc, ca]]
            })
            .collect();
    }
    out
}

/// Binary STL bytes of `facets` (normals from the corners' order), for
/// tests and tools that write parts.
pub fn write_binary(facets: &[Facet]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(facets.len() as u32).to_le_bytes());
    for f in facets {
        let n = (f[1] - f[0]).cross(&(f[2] - f[0]));
        let n = if n.norm() > 0.0 { n.normalize() } else { n };
        for v in std::iter::once(&n).chain(f.iter()) {
            for c in v.iter() {
                out.extend_from_slice(&(*c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Vec<Facet> {
        let p = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ];
        vec![
            [p[0], p[2], p[1]],
            [p[0], p[1], p[3]],
            [p[0], p[3], p[2]],
            [p[1], p[2], p[3]],
        ]
    }

    #[test]
    fn binary_round_trips_even_when_its_header_says_solid() {
        let mut bytes = write_binary(&tetra());
        bytes[..5].copy_from_slice(b"solid");
        assert_eq!(parse(&bytes).unwrap(), tetra());
    }

    #[test]
    fn ascii_reads_and_reports_lines() {
        let text = "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n";
        let facets = parse(text.as_bytes()).unwrap();
        assert_eq!(facets.len(), 1);
        assert_eq!(facets[0][1], Vector3::new(1.0, 0.0, 0.0));
        let bad = text.replace("vertex 1 0 0", "vertex 1 zero 0");
        assert_eq!(
            parse(bad.as_bytes()),
            Err(StlError::Ascii {
                line: 5,
                message: "`vertex` needs three numbers".into()
            })
        );
    }

    #[test]
    fn truncated_binary_and_garbage_are_errors() {
        let bytes = write_binary(&tetra());
        assert!(matches!(
            parse(&bytes[..bytes.len() - 7]),
            Err(StlError::Truncated { announced: 4, .. })
        ));
        assert_eq!(parse(b""), Err(StlError::Empty));
        assert!(parse(b"hello").is_err());
        assert_eq!(parse(b"solid x\nendsolid x\n"), Err(StlError::NoFacets));
    }
}
