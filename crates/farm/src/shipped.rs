//! The slave's store of what the master shipped: volumes (slices by index, per layer)
//! and shapes (by content hash), and the scenes rebuilt from them. A slice the master
//! did not ship cannot be read: the render fails and says so, it never guesses.

use brewster_geometry::{Absent, Object, Shape};
use brewster_protocol::{Compressed, SceneWire, Voxels};
use brewster_render::{ShadowLayout, ShadowMap, ShadowTile};
use brewster_scene::{Scene, SceneObject, SliceSource, VolumeInfo, VolumeLayer};
use brewster_volume::VolumeError;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};

/// One layer of a shipped volume: the slices received so far.
#[derive(Debug)]
pub struct ShippedSource {
    info: VolumeInfo,
    slices: RwLock<HashMap<u32, Arc<Voxels>>>,
    name: String,
}

impl ShippedSource {
    fn new(info: VolumeInfo, name: String) -> ShippedSource {
        ShippedSource {
            info,
            slices: RwLock::new(HashMap::new()),
            name,
        }
    }
}

impl SliceSource for ShippedSource {
    fn info(&self) -> VolumeInfo {
        self.info
    }

    fn read_slice(&self, k: usize, out: &mut Vec<f32>) -> Result<(), VolumeError> {
        let got = self
            .slices
            .read()
            .ok()
            .and_then(|s| s.get(&(k as u32)).cloned());
        match got {
            Some(v) if v.len() == self.info.slice_len() => {
                v.unpack_into(out);
                Ok(())
            }
            Some(v) => Err(VolumeError::Format {
                path: self.name.clone().into(),
                message: format!(
                    "slice {k} holds {} voxels, the volume's slices {}",
                    v.len(),
                    self.info.slice_len()
                ),
            }),
            None => Err(VolumeError::Unsupported {
                path: self.name.clone().into(),
                what: format!("slice {k} was not shipped to this slave"),
            }),
        }
    }

    fn in_memory(&self) -> bool {
        true
    }
}

/// Both layers of a shipped volume.
#[derive(Debug)]
struct ShippedVolume {
    layers: [Arc<ShippedSource>; 2],
}

/// Why a job's scene cannot be rebuilt.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The job names a volume the master never announced.
    #[error("volume {0} was never shipped")]
    UnknownVolume(u64),
    /// A shipped volume's geometry differs from the job's.
    #[error("volume {0}: the job's dimensions differ from the shipped volume's")]
    VolumeMismatch(u64),
    /// Slices sent for a volume never announced, or of the wrong size.
    #[error("volume {volume}: {why}")]
    BadSlices {
        /// The volume.
        volume: u64,
        /// What is wrong.
        why: String,
    },
    /// A job or tiles refer to shadow maps that were not announced (or were replaced).
    #[error("shadow maps {0} were never announced to this slave")]
    ShadowMaps(u64),
    /// A shadow-map tile is malformed or for an unknown light.
    #[error("light {0}: shadow-map tile {1} is malformed")]
    ShadowTile(u32, u32),
}

/// Shadow maps by light index.
pub type LightMaps = Vec<(usize, Arc<ShadowMap>)>;

/// Everything shipped to this slave.
#[derive(Debug, Default)]
pub struct Store {
    volumes: HashMap<u64, ShippedVolume>,
    shapes: HashMap<u64, Arc<dyn Object>>,
    /// The announced shadow maps (id; per light, the tiles held so far).
    maps: Option<(u64, LightMaps)>,
}

impl Store {
    /// New shadow maps were announced: forget the old ones.
    pub fn shadow_maps(&mut self, id: u64, layouts: &[ShadowLayout]) {
        self.maps = Some((
            id,
            layouts
                .iter()
                .map(|l| (l.light, Arc::new(ShadowMap::empty(l))))
                .collect(),
        ));
    }

    /// Tiles of the current maps arrived.
    pub fn shadow_tiles(
        &mut self,
        id: u64,
        light: u32,
        tiles: Vec<(u32, Vec<u8>)>,
    ) -> Result<(), StoreError> {
        let Some((held, maps)) = &mut self.maps else {
            return Err(StoreError::ShadowMaps(id));
        };
        if *held != id {
            return Err(StoreError::ShadowMaps(id));
        }
        let Some((_, map)) = maps.iter_mut().find(|(l, _)| *l == light as usize) else {
            return Err(StoreError::ShadowTile(light, 0));
        };
        let map = Arc::make_mut(map);
        for (t, data) in tiles {
            let r = map.tile_region(t);
            let ok = (t as usize) < map.tiles.len()
                && brewster_protocol::shadows::unpack(&data, r.pixels() as usize, map.bins.n)
                    .is_ok_and(|(offsets, knots)| {
                        map.insert(t, Arc::new(ShadowTile { offsets, knots }))
                    });
            if !ok {
                return Err(StoreError::ShadowTile(light, t));
            }
        }
        Ok(())
    }

    /// The maps a job lit with `id` uses.
    pub fn maps(&self, id: u64) -> Result<LightMaps, StoreError> {
        match &self.maps {
            Some((held, maps)) if *held == id => Ok(maps.clone()),
            _ => Err(StoreError::ShadowMaps(id)),
        }
    }

    /// A volume's geometry was announced; a volume announced again with another geometry
    /// starts afresh.
    pub fn volume(&mut self, id: u64, info: VolumeInfo) {
        let same = self
            .volumes
            .get(&id)
            .is_some_and(|v| v.layers[0].info == info);
        if !same {
            let layer = |l| {
                Arc::new(ShippedSource::new(
                    info,
                    format!("shipped volume {id} layer {l}"),
                ))
            };
            self.volumes.insert(
                id,
                ShippedVolume {
                    layers: [layer(0), layer(1)],
                },
            );
        }
    }

    /// Slices arrived.
    pub fn slices(
        &mut self,
        volume: u64,
        layer: u8,
        slices: Vec<(u32, Compressed)>,
    ) -> Result<(), StoreError> {
        let v = self
            .volumes
            .get(&volume)
            .ok_or(StoreError::UnknownVolume(volume))?;
        let l = v
            .layers
            .get(layer as usize)
            .ok_or_else(|| StoreError::BadSlices {
                volume,
                why: format!("no layer {layer}"),
            })?;
        let info = l.info;
        let mut map = l.slices.write().map_err(|_| StoreError::BadSlices {
            volume,
            why: "store poisoned".into(),
        })?;
        for (k, c) in slices {
            if k as usize >= info.dims[2] {
                return Err(StoreError::BadSlices {
                    volume,
                    why: format!("slice {k} is outside the volume's {} slices", info.dims[2]),
                });
            }
            let vox = c
                .decompress(info.slice_len())
                .map_err(|why| StoreError::BadSlices {
                    volume,
                    why: format!("slice {k}: {why}"),
                })?;
            map.insert(k, Arc::new(vox));
        }
        Ok(())
    }

    /// Forget slices (both layers).
    pub fn drop_slices(&mut self, volume: u64, slices: &[u32]) {
        if let Some(v) = self.volumes.get(&volume) {
            for l in &v.layers {
                if let Ok(mut m) = l.slices.write() {
                    for k in slices {
                        m.remove(k);
                    }
                }
            }
        }
    }

    /// A shape arrived.
    pub fn shape(&mut self, id: u64, shape: Shape) {
        self.shapes.insert(id, shape.into_object());
    }

    /// The scene of a job: shipped volumes and shapes, stand-ins for objects this slave
    /// was not sent (returned, to check afterwards that no ray needed them).
    pub fn scene(&self, w: &SceneWire) -> Result<(Scene, Vec<Arc<Absent>>), StoreError> {
        let volume = match &w.volume {
            None => None,
            Some(v) => {
                let s = self
                    .volumes
                    .get(&v.id)
                    .ok_or(StoreError::UnknownVolume(v.id))?;
                if s.layers[0].info != v.info {
                    return Err(StoreError::VolumeMismatch(v.id));
                }
                Some(VolumeLayer {
                    source: s.layers[0].clone(),
                    labels: v
                        .labels
                        .then(|| s.layers[1].clone() as Arc<dyn SliceSource>),
                    classification: v.classification.clone(),
                    interpolation: v.interpolation,
                })
            }
        };
        let mut absent = Vec::new();
        let objects = w
            .objects
            .iter()
            .map(|o| {
                let object = match self.shapes.get(&o.shape) {
                    Some(s) => s.clone(),
                    None => {
                        let a = Arc::new(Absent::new(o.bounds, o.solid));
                        absent.push(a.clone());
                        a as Arc<dyn Object>
                    }
                };
                SceneObject {
                    object,
                    material: o.material,
                    role: o.role.clone(),
                }
            })
            .collect();
        let scene = Scene {
            materials: w.materials.clone(),
            volume,
            objects,
            lights: w.lights.clone(),
            camera: w.camera,
            settings: w.settings.clone(),
            world: brewster_scene::WorldFrame::default(),
        };
        Ok((scene, absent))
    }
}
