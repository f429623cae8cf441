//! Mesh geoms: the vertices of an STL file (binary or ASCII, read by `stl_io`), scaled as the
//! `<mesh>` says. MuJoCo collides a mesh as its convex hull, and so does sdkre: the builder makes
//! a convex-hull collider of these points. MuJoCo moves a mesh into its inertial frame and moves
//! the geom's frame by the same amount, so the vertices end up at `geom pos + geom quat · (scale ·
//! vertex)` in the body; here the points stay in the geom frame and the geom's pose is applied
//! as for any geom.

use std::sync::Arc;

use crate::math::Vector;

use super::*;

/// Reads an STL file's distinct vertices.
fn read_stl(files: Files<'_>, path: &Path) -> Result<Vec<[f32; 3]>, String> {
    let bytes = files(path).map_err(|e| format!("cannot read the mesh {}: {e}", path.display()))?;
    let mut reader = std::io::Cursor::new(bytes);
    let mesh = stl_io::read_stl(&mut reader)
        .map_err(|e| format!("{} is not an STL file stl_io can read: {e}", path.display()))?;
    if mesh.vertices.len() < 4 {
        return Err(format!(
            "{} has {} vertices: a mesh collider needs at least 4 that span a volume",
            path.display(),
            mesh.vertices.len()
        ));
    }
    Ok(mesh.vertices.iter().map(|v| [v[0], v[1], v[2]]).collect())
}

/// The vertices of the STL file at `path`, scaled.
pub fn mesh_points(files: Files<'_>, path: &Path, scale: Vector) -> Result<Vec<Vector>, String> {
    Ok(read_stl(files, path)?
        .iter()
        .map(|v| Vector::new(v[0], v[1], v[2]) * scale)
        .collect())
}

impl Reader<'_> {
    /// Fills in the points of every mesh geom that collides, once the whole document (its
    /// assets and contact pairs included) has been read. Visual meshes are never loaded.
    pub(super) fn resolve_meshes(&mut self) -> Result<(), MjcfError> {
        for (body, k, name, line) in std::mem::take(&mut self.pending_meshes) {
            let g = &self.bodies[body].geoms[k];
            let paired = g
                .name
                .as_deref()
                .is_some_and(|n| self.pairs.iter().any(|(a, b, _)| a == n || b == n));
            if !g.collides() && !paired {
                continue;
            }
            let err = |message: String| MjcfError {
                file: self.file.display().to_string(),
                line,
                message,
            };
            let Some((path, scale, _)) = self.meshes.get(&name).cloned() else {
                return Err(err(format!(
                    "the geom's mesh `{name}` is not an <asset><mesh>"
                )));
            };
            let key = (
                path.clone(),
                [scale.x.to_bits(), scale.y.to_bits(), scale.z.to_bits()],
            );
            let points = match self.mesh_cache.get(&key) {
                Some(p) => p.clone(),
                None => {
                    let raw = read_stl(self.files, &path).map_err(err)?;
                    let p: Arc<Vec<Vector>> = Arc::new(
                        raw.iter()
                            .map(|v| Vector::new(v[0], v[1], v[2]) * scale)
                            .collect(),
                    );
                    self.mesh_cache.insert(key, p.clone());
                    p
                }
            };
            self.bodies[body].geoms[k].shape = Shape::Mesh { points };
        }
        Ok(())
    }
}
