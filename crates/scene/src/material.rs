use brewster_math::Vec3;
use brewster_volume::MaterialId;
use serde::{Deserialize, Serialize};

/// How a material responds to light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Shading {
    /// Emission–absorption only: the colour, unlit.
    None,
    /// Phong: ambient + diffuse + specular (normals from volume gradients or surfaces).
    #[default]
    Phong,
}

/// Optical properties, shared by volume samples and geometric surfaces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The name scenes refer to.
    pub name: String,
    /// Linear RGB albedo / emission colour.
    pub color: Vec3,
    /// Volume: opacity accumulated over `unit_distance` of ray. Surface: opacity of one
    /// crossing. In `[0, 1]`.
    pub opacity: f32,
    /// The length over which volume `opacity` is reached (world units).
    pub unit_distance: f32,
    /// Shading model.
    pub shading: Shading,
    /// Ambient coefficient.
    pub ambient: f32,
    /// Diffuse coefficient.
    pub diffuse: f32,
    /// Specular coefficient.
    pub specular: f32,
    /// Specular exponent.
    pub shininess: f32,
    /// A surface texture multiplying `color` (geometry only).
    #[serde(default)]
    pub texture: Option<crate::Texture>,
}

impl Material {
    /// A Phong material with the usual coefficients.
    pub fn new(name: &str, color: Vec3, opacity: f32) -> Material {
        Material {
            name: name.to_owned(),
            color,
            opacity,
            unit_distance: 1.0,
            shading: Shading::Phong,
            ambient: 0.2,
            diffuse: 0.8,
            specular: 0.2,
            shininess: 20.0,
            texture: None,
        }
    }

    /// Volume extinction coefficient σ per world unit: `1 − exp(−σ · unit) = opacity`.
    pub fn extinction(&self) -> f32 {
        let a = self.opacity.clamp(0.0, 1.0);
        if a <= 0.0 {
            0.0
        } else {
            // Opacity 1 is "opaque within a unit": cap where exp(−σ·unit) underflows 1e-7.
            -(1.0 - a).max(1e-7).ln() / self.unit_distance.max(f32::MIN_POSITIVE)
        }
    }
}

/// The material database: id 0 is reserved for "empty".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaterialDb {
    materials: Vec<Material>,
}

impl Default for MaterialDb {
    fn default() -> Self {
        let mut empty = Material::new("empty", Vec3::ZERO, 0.0);
        empty.shading = Shading::None;
        MaterialDb {
            materials: vec![empty],
        }
    }
}

impl MaterialDb {
    /// Add or replace (by name) a material; returns its id.
    pub fn add(&mut self, m: Material) -> MaterialId {
        if let Some(id) = self.id(&m.name) {
            self.materials[id as usize] = m;
            id
        } else {
            self.materials.push(m);
            (self.materials.len() - 1) as MaterialId
        }
    }

    /// The id of a named material.
    pub fn id(&self, name: &str) -> Option<MaterialId> {
        self.materials
            .iter()
            .position(|m| m.name == name)
            .map(|i| i as MaterialId)
    }

    /// The material with id `id` (the empty material for unknown ids).
    pub fn get(&self, id: MaterialId) -> &Material {
        self.materials
            .get(id as usize)
            .unwrap_or(&self.materials[0])
    }

    /// Number of materials including "empty".
    pub fn len(&self) -> usize {
        self.materials.len()
    }

    /// True when only "empty" exists.
    pub fn is_empty(&self) -> bool {
        self.materials.len() <= 1
    }

    /// All materials, by id.
    pub fn iter(&self) -> impl Iterator<Item = &Material> {
        self.materials.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extinction_reproduces_opacity_over_unit_distance() {
        let mut m = Material::new("m", Vec3::ONE, 0.3);
        m.unit_distance = 2.0;
        let s = m.extinction();
        assert!(((1.0 - (-s * 2.0).exp()) - 0.3).abs() < 1e-6);
        assert_eq!(Material::new("z", Vec3::ONE, 0.0).extinction(), 0.0);
    }

    #[test]
    fn database_reserves_empty_and_replaces_by_name() {
        let mut db = MaterialDb::default();
        let a = db.add(Material::new("skin", Vec3::ONE, 0.1));
        assert_eq!(a, 1);
        let b = db.add(Material::new("skin", Vec3::ZERO, 0.5));
        assert_eq!(a, b);
        assert_eq!(db.get(a).opacity, 0.5);
        assert_eq!(db.id("empty"), Some(0));
    }
}
