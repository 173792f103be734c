//! The checkpoint file's little-endian encoding: a writer and a reader of its numbers, lengths
//! and materials (the reader's errors name the file and what is wrong).

use std::path::Path;

use crate::error::{DemError, Result};
use crate::model::materials::Material;

/// A checkpoint error naming the file: `problem` says what is wrong.
pub(crate) fn corrupt(path: &Path, problem: impl Into<String>) -> DemError {
    DemError::Checkpoint {
        path: path.display().to_string(),
        problem: problem.into(),
    }
}

pub(crate) struct Writer(pub(crate) Vec<u8>);

impl Writer {
    pub(crate) fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f64s(&mut self, v: &[f64]) {
        v.iter().for_each(|&x| self.f64(x));
    }
    pub(crate) fn bytes(&mut self, v: &[u8]) {
        self.u64(v.len() as u64);
        self.0.extend_from_slice(v);
    }
    pub(crate) fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.u32(x));
    }
    pub(crate) fn material(&mut self, m: &Material) {
        self.f64s(&[
            m.youngs_modulus,
            m.poisson_ratio,
            m.density,
            m.friction,
            m.restitution,
            m.rolling_friction,
        ]);
    }
}

pub(crate) struct Reader<'a> {
    pub(crate) data: &'a [u8],
    pub(crate) at: usize,
    pub(crate) path: &'a Path,
}

impl Reader<'_> {
    pub(crate) fn take(&mut self, n: usize) -> Result<&[u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(corrupt(
                self.path,
                format!("truncated: needs {n} more bytes at byte {}", self.at),
            ));
        };
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }
    pub(crate) fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    pub(crate) fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    pub(crate) fn u64(&mut self) -> Result<u64> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(a))
    }
    pub(crate) fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    pub(crate) fn f64x3(&mut self) -> Result<[f64; 3]> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }
    pub(crate) fn len(&mut self, element: usize, what: &str) -> Result<usize> {
        let n = self.u64()?;
        let remaining = (self.data.len() - self.at) as u64;
        if n.saturating_mul(element as u64) > remaining {
            return Err(corrupt(
                self.path,
                format!("{what}: {n} elements do not fit the file"),
            ));
        }
        Ok(n as usize)
    }
    pub(crate) fn bytes(&mut self, what: &str) -> Result<Vec<u8>> {
        let n = self.len(1, what)?;
        Ok(self.take(n)?.to_vec())
    }
    pub(crate) fn u32s(&mut self, what: &str) -> Result<Vec<u32>> {
        let n = self.len(4, what)?;
        (0..n).map(|_| self.u32()).collect()
    }
    pub(crate) fn material(&mut self) -> Result<Material> {
        Ok(Material {
            youngs_modulus: self.f64()?,
            poisson_ratio: self.f64()?,
            density: self.f64()?,
            friction: self.f64()?,
            restitution: self.f64()?,
            rolling_friction: self.f64()?,
        })
    }
    pub(crate) fn count(&mut self, limit: u64, what: &str) -> Result<usize> {
        let n = u64::from(self.u32()?);
        if n > limit {
            return Err(corrupt(
                self.path,
                format!("{what}: {n} is more than the file can hold"),
            ));
        }
        Ok(n as usize)
    }
}
