//! A mug's mesh written the way people's files are: millimetres or
//! centimetres, y-up, turned and moved anywhere, STL, an open rim (the rim's
//! faces missing between the outer and inner wall). Every procedural mug is
//! already two overlapping shells (body and handle). What `lhgd mug import`
//! is tested and evaluated on (`lab/tests/import.rs`, `lhgd eval`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use lhgd_engine::geometry::{Pose, Rot, Vec3, compose, pose, random_rotation};
use lhgd_engine::scene::Mug;
use lhgd_engine::scene::mesh::TriMesh;
use rand::{Rng, RngExt};

/// How a mesh file is written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Form {
    /// File units per metre (1000: millimetres).
    pub per_metre: f32,
    pub y_up: bool,
    pub stl: bool,
    pub open_rim: bool,
}

/// The forms the tests and the evaluation cycle through.
pub const FORMS: [Form; 4] = [
    Form {
        per_metre: 1000.0,
        y_up: true,
        stl: false,
        open_rim: false,
    },
    Form {
        per_metre: 100.0,
        y_up: false,
        stl: true,
        open_rim: false,
    },
    Form {
        per_metre: 1.0,
        y_up: false,
        stl: false,
        open_rim: true,
    },
    Form {
        per_metre: 1000.0,
        y_up: true,
        stl: true,
        open_rim: true,
    },
];

impl Form {
    /// "mm, y-up, STL, open rim".
    pub fn describe(&self) -> String {
        let units = if self.per_metre == 1000.0 {
            "mm"
        } else if self.per_metre == 100.0 {
            "cm"
        } else {
            "m"
        };
        let mut s = format!(
            "{units}, {}, {}",
            if self.y_up { "y-up" } else { "turned anywhere" },
            if self.stl { "STL" } else { "OBJ" }
        );
        if self.open_rim {
            s += ", open rim";
        }
        s
    }

    /// The turn from z-up to this form's up axis (−90° about x: z → y).
    fn up(&self) -> Pose {
        if self.y_up {
            pose(Rot::from_rotation_x(-std::f32::consts::FRAC_PI_2), Vec3::ZERO)
        } else {
            Pose::IDENTITY
        }
    }
}

/// A written file and where it put the mug.
#[derive(Debug, Clone)]
pub struct Written {
    pub path: PathBuf,
    pub form: Form,
    /// The mug frame → the file's frame, in metres (scale apart): what an
    /// import must undo.
    pub mug_to_file: Pose,
}

/// ASCII STL: shared vertices repeated per facet, as exporters write them.
fn stl_text(mesh: &TriMesh) -> String {
    let mut s = String::from("solid mug\n");
    for t in &mesh.triangles {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in t {
            let v = mesh.vertices[i as usize];
            let _ = writeln!(s, "   vertex {} {} {}", v.x, v.y, v.z);
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid mug\n");
    s
}

/// The rim's faces (all three corners at the mug's top) removed.
fn without_rim(mesh: &TriMesh) -> TriMesh {
    let top = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f32::NEG_INFINITY, f32::max);
    let at_top = |i: u32| (mesh.vertices[i as usize].z - top).abs() < 1e-6;
    TriMesh {
        vertices: mesh.vertices.clone(),
        triangles: mesh
            .triangles
            .iter()
            .copied()
            .filter(|t| !t.iter().all(|&i| at_top(i)))
            .collect(),
    }
}

/// Write `mug` in `form` into `dir` as `<name>.obj|stl`, turned about every
/// axis and moved up to 20 cm by `rng` (for a y-up form the turn keeps the
/// body upright in the file, as a modeller's export would).
pub fn write<R: Rng + ?Sized>(
    mug: &Mug,
    form: Form,
    dir: &Path,
    name: &str,
    rng: &mut R,
) -> std::io::Result<Written> {
    let shift = Vec3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
    );
    let turn = if form.y_up {
        Rot::from_rotation_z(rng.random_range(0.0..std::f32::consts::TAU))
    } else {
        random_rotation(rng)
    };
    let mug_to_file = compose(&form.up(), &pose(turn, shift));
    let base = if form.open_rim {
        without_rim(&mug.mesh)
    } else {
        mug.mesh.clone()
    };
    let file = TriMesh {
        vertices: base
            .vertices
            .iter()
            .map(|&v| mug_to_file.transform_point(v) * form.per_metre)
            .collect(),
        triangles: base.triangles.clone(),
    };
    let path = dir.join(format!("{name}.{}", if form.stl { "stl" } else { "obj" }));
    let text = if form.stl {
        stl_text(&file)
    } else {
        file.to_obj("a user's mug")
    };
    std::fs::write(&path, text)?;
    Ok(Written {
        path,
        form,
        mug_to_file,
    })
}
