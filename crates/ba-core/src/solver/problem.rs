//! The problem model: typed parameter blocks and the residual blocks that tie them.
//!
//! A parameter block has a human name ("point 17", "camera left intrinsics"), a
//! [`BlockKind`] (which decides the Schur split, see [`super::options::Elimination`]), a
//! [`Manifold`] and its ambient values. It is free, fixed, or has chosen tangent coordinates
//! fixed (`k3`) or tied together (`fx = fy`). The engine solves for the *reduced* tangent
//! `δ_red ∈ R^k` with the natural tangent `δ = A δ_red`, where `A` (n × k) has one column per
//! free coordinate or tied group: a 1 in every row of the group. Tied coordinates move by the
//! same amount, so they stay equal only if they start equal ([`Problem::tie_coordinates`] checks
//! that for Euclidean coordinates).
//!
//! A residual block is a boxed [`Residual`] touching at most [`MAX_BLOCKS_PER_RESIDUAL`]
//! distinct blocks, with a standard deviation σ (the residual is divided by σ) and a
//! [`Loss`]. Intrinsics blocks may be shared by any number of residuals.

use super::loss::Loss;
use super::manifold::Manifold;
use super::residual::Residual;
use crate::{Error, Result};

/// Most blocks one residual may touch (a spline reprojection touches 4 control poses,
/// extrinsics, intrinsics and a point).
pub const MAX_BLOCKS_PER_RESIDUAL: usize = 10;

/// A parameter block of a [`Problem`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BlockId(pub u32);

/// A residual block of a [`Problem`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ResidualId(pub u32);

/// What a parameter block describes; the Schur split is chosen by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BlockKind {
    /// A 3-D point (eliminated in structure from motion).
    Point,
    /// A camera pose `cam_from_world` (or a BAL camera: pose and intrinsics together).
    CameraPose,
    /// A per-frame target pose `rig_from_target` (eliminated in calibration against a target).
    TargetPose,
    /// Camera intrinsics (4–9 values).
    Intrinsics,
    /// Rig extrinsics `rig_from_camera`.
    Extrinsics,
    /// A trajectory control pose.
    ControlPose,
    /// Anything else.
    Other,
}

impl BlockKind {
    /// Whether the block's free parameters count as `pose_parameters` in the solve summary.
    pub fn is_pose(self) -> bool {
        matches!(
            self,
            BlockKind::CameraPose | BlockKind::TargetPose | BlockKind::ControlPose
        )
    }
}

/// How a residual is weighted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualOptions {
    /// Standard deviation of each residual row (finite, > 0); the engine minimises
    /// `½ Σ ρ(‖r/σ‖²)`.
    pub sigma: f64,
    /// Robust loss applied to `‖r/σ‖²`.
    pub loss: Loss,
}

impl Default for ResidualOptions {
    fn default() -> Self {
        ResidualOptions {
            sigma: 1.0,
            loss: Loss::TRIVIAL,
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct BlockInfo {
    pub name: String,
    pub kind: BlockKind,
    pub manifold: Manifold,
    /// Offset of the ambient values in `Problem::values`.
    pub offset: usize,
    pub ambient: usize,
    pub tangent: usize,
    pub fixed: bool,
    /// Per tangent coordinate: held constant.
    pub fixed_coords: Vec<bool>,
    /// Groups of tangent coordinates that move together.
    pub ties: Vec<Vec<usize>>,
}

impl BlockInfo {
    /// The reduced-tangent map `A` (n × k, row-major) or `None` when it is the identity;
    /// `k = 0` means the block has no free coordinate.
    pub(crate) fn tangent_map(&self) -> (usize, Option<Vec<f64>>) {
        if self.fixed {
            return (0, None);
        }
        if self.ties.is_empty() && !self.fixed_coords.iter().any(|&f| f) {
            return (self.tangent, None);
        }
        let n = self.tangent;
        let mut group_of = vec![usize::MAX; n];
        let mut columns = 0;
        for i in 0..n {
            if self.fixed_coords[i] || group_of[i] != usize::MAX {
                continue;
            }
            let tie = self.ties.iter().find(|g| g.contains(&i));
            match tie {
                Some(g) => {
                    for &j in g {
                        group_of[j] = columns;
                    }
                }
                None => group_of[i] = columns,
            }
            columns += 1;
        }
        let mut a = vec![0.0; n * columns];
        for (i, &g) in group_of.iter().enumerate() {
            if g != usize::MAX && !self.fixed_coords[i] {
                a[i * columns + g] = 1.0;
            }
        }
        (columns, Some(a))
    }
}

pub(crate) struct ResidualBlock {
    pub residual: Box<dyn Residual>,
    pub dim: usize,
    /// Range into `Problem::residual_blocks`.
    pub blocks: std::ops::Range<usize>,
    pub options: ResidualOptions,
}

/// A nonlinear least-squares problem: parameter blocks and residual blocks.
#[derive(Default)]
pub struct Problem {
    pub(crate) blocks: Vec<BlockInfo>,
    pub(crate) values: Vec<f64>,
    pub(crate) residuals: Vec<ResidualBlock>,
    pub(crate) residual_blocks: Vec<BlockId>,
}

impl Problem {
    /// An empty problem.
    pub fn new() -> Self {
        Problem::default()
    }

    /// Adds a free parameter block with its initial `values` (validated by the manifold).
    pub fn add_block(
        &mut self,
        name: impl Into<String>,
        kind: BlockKind,
        manifold: Manifold,
        values: &[f64],
    ) -> Result<BlockId> {
        let name = name.into();
        manifold
            .validate(values)
            .map_err(|msg| Error::invalid_argument(format!("block `{name}`"), msg))?;
        let id = BlockId(u32::try_from(self.blocks.len()).map_err(|_| too_many("blocks"))?);
        let tangent = manifold.tangent_dim(values.len());
        self.blocks.push(BlockInfo {
            name,
            kind,
            manifold,
            offset: self.values.len(),
            ambient: values.len(),
            tangent,
            fixed: false,
            fixed_coords: vec![false; tangent],
            ties: Vec::new(),
        });
        self.values.extend_from_slice(values);
        Ok(id)
    }

    /// Adds a residual block touching `blocks` (distinct, at most
    /// [`MAX_BLOCKS_PER_RESIDUAL`]), in the order the residual's `evaluate` expects them.
    pub fn add_residual(
        &mut self,
        residual: impl Residual + 'static,
        blocks: &[BlockId],
        options: ResidualOptions,
    ) -> Result<ResidualId> {
        self.add_boxed_residual(Box::new(residual), blocks, options)
    }

    /// [`Problem::add_residual`] for an already boxed residual.
    pub fn add_boxed_residual(
        &mut self,
        residual: Box<dyn Residual>,
        blocks: &[BlockId],
        options: ResidualOptions,
    ) -> Result<ResidualId> {
        if blocks.is_empty() || blocks.len() > MAX_BLOCKS_PER_RESIDUAL {
            return Err(Error::Invalid(format!(
                "a residual must touch 1 to {MAX_BLOCKS_PER_RESIDUAL} blocks, got {}",
                blocks.len()
            )));
        }
        for (i, b) in blocks.iter().enumerate() {
            self.block(*b)?;
            if blocks[..i].contains(b) {
                return Err(Error::Invalid(format!(
                    "residual touches block `{}` twice",
                    self.blocks[b.0 as usize].name
                )));
            }
        }
        if !(options.sigma.is_finite() && options.sigma > 0.0) {
            return Err(Error::Invalid(format!(
                "residual sigma must be finite and positive, got {}",
                options.sigma
            )));
        }
        let dim = residual.dim();
        if dim == 0 {
            return Err(Error::Invalid(
                "a residual must have at least one row".into(),
            ));
        }
        let id =
            ResidualId(u32::try_from(self.residuals.len()).map_err(|_| too_many("residuals"))?);
        let start = self.residual_blocks.len();
        self.residual_blocks.extend_from_slice(blocks);
        self.residuals.push(ResidualBlock {
            residual,
            dim,
            blocks: start..self.residual_blocks.len(),
            options,
        });
        Ok(id)
    }

    /// Holds the whole block constant (`true`) or frees it again (`false`).
    pub fn set_fixed(&mut self, id: BlockId, fixed: bool) -> Result<()> {
        self.block_mut(id)?.fixed = fixed;
        Ok(())
    }

    /// Holds the listed tangent coordinates constant (e.g. `k3` of a Brown block).
    pub fn fix_coordinates(&mut self, id: BlockId, coords: &[usize]) -> Result<()> {
        let b = self.block_mut(id)?;
        for &c in coords {
            if c >= b.tangent {
                return Err(Error::Invalid(format!(
                    "block `{}` has {} tangent coordinates, cannot fix coordinate {c}",
                    b.name, b.tangent
                )));
            }
            b.fixed_coords[c] = true;
        }
        Ok(())
    }

    /// Ties the listed tangent coordinates so they move together (`fx = fy`). Euclidean
    /// coordinates of a group must start equal.
    pub fn tie_coordinates(&mut self, id: BlockId, coords: &[usize]) -> Result<()> {
        let values = self.values(id)?.to_vec();
        let b = self.block_mut(id)?;
        if coords.len() < 2 {
            return Err(Error::Invalid(
                "a tie needs at least two coordinates".into(),
            ));
        }
        for &c in coords {
            if c >= b.tangent {
                return Err(Error::Invalid(format!(
                    "block `{}` has {} tangent coordinates, cannot tie coordinate {c}",
                    b.name, b.tangent
                )));
            }
            if b.ties.iter().any(|g| g.contains(&c)) {
                return Err(Error::Invalid(format!(
                    "coordinate {c} of block `{}` is already tied",
                    b.name
                )));
            }
        }
        // Ambient index of a tangent coordinate, where it is Euclidean.
        let ambient_of = |c: usize| match b.manifold {
            Manifold::Euclidean => Some(c),
            Manifold::Pose => (c >= 6).then_some(c + 1),
            Manifold::Rotation => None,
        };
        if let (Some(first), true) = (ambient_of(coords[0]), coords.len() > 1) {
            for &c in &coords[1..] {
                if let Some(a) = ambient_of(c) {
                    if values[a] != values[first] {
                        return Err(Error::invalid_argument(
                            format!("block `{}`", b.name),
                            format!(
                                "tied coordinates {} and {c} start at different values",
                                coords[0]
                            ),
                        ));
                    }
                }
            }
        }
        b.ties.push(coords.to_vec());
        Ok(())
    }

    /// The block's current ambient values.
    pub fn values(&self, id: BlockId) -> Result<&[f64]> {
        let b = self.block(id)?;
        Ok(&self.values[b.offset..b.offset + b.ambient])
    }

    /// Replaces the block's values (validated by its manifold).
    pub fn set_values(&mut self, id: BlockId, values: &[f64]) -> Result<()> {
        let b = self.block(id)?;
        if values.len() != b.ambient {
            return Err(Error::Invalid(format!(
                "block `{}` has {} values, got {}",
                b.name,
                b.ambient,
                values.len()
            )));
        }
        b.manifold
            .validate(values)
            .map_err(|msg| Error::invalid_argument(format!("block `{}`", b.name), msg))?;
        let (o, n) = (b.offset, b.ambient);
        self.values[o..o + n].copy_from_slice(values);
        Ok(())
    }

    /// The block's human name.
    pub fn name(&self, id: BlockId) -> Result<&str> {
        Ok(&self.block(id)?.name)
    }

    /// The block's kind.
    pub fn kind(&self, id: BlockId) -> Result<BlockKind> {
        Ok(self.block(id)?.kind)
    }

    /// Number of parameter blocks.
    pub fn num_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Number of residual blocks.
    pub fn num_residuals(&self) -> usize {
        self.residuals.len()
    }

    /// The blocks a residual touches.
    pub fn residual_blocks(&self, id: ResidualId) -> Result<&[BlockId]> {
        let r = self
            .residuals
            .get(id.0 as usize)
            .ok_or_else(|| Error::Invalid(format!("no residual {}", id.0)))?;
        Ok(&self.residual_blocks[r.blocks.clone()])
    }

    /// Number of free (reduced) tangent coordinates of the block.
    pub fn free_dim(&self, id: BlockId) -> Result<usize> {
        Ok(self.block(id)?.tangent_map().0)
    }

    pub(crate) fn block(&self, id: BlockId) -> Result<&BlockInfo> {
        self.blocks
            .get(id.0 as usize)
            .ok_or_else(|| Error::Invalid(format!("no parameter block {}", id.0)))
    }

    fn block_mut(&mut self, id: BlockId) -> Result<&mut BlockInfo> {
        self.blocks
            .get_mut(id.0 as usize)
            .ok_or_else(|| Error::Invalid(format!("no parameter block {}", id.0)))
    }
}

fn too_many(what: &str) -> Error {
    Error::Invalid(format!("too many {what} (at most 2^32)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_map_fixes_and_ties() {
        let mut p = Problem::new();
        let k = p
            .add_block(
                "cam",
                BlockKind::Intrinsics,
                Manifold::Euclidean,
                &[500.0, 500.0, 320.0, 240.0, 0.1],
            )
            .unwrap();
        p.tie_coordinates(k, &[0, 1]).unwrap();
        p.fix_coordinates(k, &[4]).unwrap();
        let (cols, a) = p.block(k).unwrap().tangent_map();
        assert_eq!(cols, 3);
        let a = a.unwrap();
        assert_eq!(&a[0..3], &[1.0, 0.0, 0.0]);
        assert_eq!(&a[3..6], &[1.0, 0.0, 0.0]);
        assert_eq!(&a[6..9], &[0.0, 1.0, 0.0]);
        assert_eq!(&a[9..12], &[0.0, 0.0, 1.0]);
        assert_eq!(&a[12..15], &[0.0, 0.0, 0.0]);
        assert_eq!(p.free_dim(k).unwrap(), 3);
    }

    #[test]
    fn ties_must_start_equal() {
        let mut p = Problem::new();
        let k = p
            .add_block(
                "cam",
                BlockKind::Intrinsics,
                Manifold::Euclidean,
                &[500.0, 501.0],
            )
            .unwrap();
        assert!(p.tie_coordinates(k, &[0, 1]).is_err());
        assert!(p.fix_coordinates(k, &[2]).is_err());
    }
}
