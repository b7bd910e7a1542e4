//! The master's side of shipping: ids for the volumes and shapes of the scenes it runs,
//! the scene as it crosses the wire, and a bounded cache of packed slices so that four
//! slaves needing one slice read it from the source once.

use crate::FarmError;
use brewster_geometry::Shape;
use brewster_protocol::{Compressed, ObjectWire, SceneWire, VolumeWire, Voxels};
use brewster_scene::{Scene, SliceSource};
use std::collections::{HashMap, VecDeque};
use std::hash::{Hash, Hasher};
use std::sync::Arc;

/// A registered volume: both layers' sources.
pub(crate) struct Registered {
    pub source: Arc<dyn SliceSource>,
    pub labels: Option<Arc<dyn SliceSource>>,
}

/// Ids of everything shipped.
#[derive(Default)]
pub(crate) struct Registry {
    /// Volume id → sources (kept alive, so pointers are never reused for another volume).
    pub volumes: HashMap<u64, Registered>,
    by_ptr: HashMap<(usize, usize), u64>,
    /// Shape id → the shape (content-addressed).
    pub shapes: HashMap<u64, Arc<Shape>>,
    /// Shape bytes, for the shipping figures.
    pub shape_bytes: HashMap<u64, u64>,
    cache: SliceCache,
}

fn ptr<T: ?Sized>(a: &Arc<T>) -> usize {
    Arc::as_ptr(a) as *const () as usize
}

impl Registry {
    /// The scene as it crosses the wire, registering its volume and shapes.
    pub fn wire(&mut self, scene: &Scene) -> Result<SceneWire, FarmError> {
        let volume = match &scene.volume {
            None => None,
            Some(v) => {
                let key = (ptr(&v.source), v.labels.as_ref().map_or(0, ptr));
                let next = self.volumes.len() as u64 + 1;
                let id = *self.by_ptr.entry(key).or_insert(next);
                self.volumes.entry(id).or_insert_with(|| Registered {
                    source: v.source.clone(),
                    labels: v.labels.clone(),
                });
                Some(VolumeWire {
                    id,
                    info: v.source.info(),
                    labels: v.labels.is_some(),
                    classification: v.classification.clone(),
                    interpolation: v.interpolation,
                })
            }
        };
        let mut objects = Vec::with_capacity(scene.objects.len());
        for (i, o) in scene.objects.iter().enumerate() {
            let shape = o.object.describe().ok_or(FarmError::Unshippable(i))?;
            let bytes =
                bincode::serialize(&shape).map_err(|e| FarmError::Internal(e.to_string()))?;
            let mut h = std::collections::hash_map::DefaultHasher::new();
            bytes.hash(&mut h);
            let id = h.finish();
            self.shape_bytes.insert(id, bytes.len() as u64);
            self.shapes.entry(id).or_insert_with(|| Arc::new(shape));
            objects.push(ObjectWire {
                shape: id,
                bounds: o.object.bounds(),
                solid: o.object.is_solid(),
                material: o.material,
                role: o.role.clone(),
            });
        }
        Ok(SceneWire {
            materials: scene.materials.clone(),
            volume,
            objects,
            lights: scene.lights.clone(),
            camera: scene.camera,
            settings: scene.settings.clone(),
        })
    }

    /// Slice `z` of layer `layer` of volume `id`, packed and compressed, with its
    /// packed size (what the slave will hold).
    pub fn slice(&mut self, id: u64, layer: u8, z: u32) -> Result<Arc<Slice>, FarmError> {
        if let Some(v) = self.cache.get(&(id, layer, z)) {
            return Ok(v);
        }
        let r = self
            .volumes
            .get(&id)
            .ok_or(FarmError::Internal(format!("volume {id} unknown")))?;
        let src = match layer {
            0 => &r.source,
            _ => r
                .labels
                .as_ref()
                .ok_or(FarmError::Internal(format!("volume {id} has no labels")))?,
        };
        let mut buf = Vec::with_capacity(src.info().slice_len());
        src.read_slice(z as usize, &mut buf)?;
        let packed = Voxels::pack(&buf);
        let v = Arc::new(Slice {
            held: packed.bytes() as u64,
            wire: Compressed::new(&packed),
        });
        self.cache.put((id, layer, z), v.clone());
        Ok(v)
    }
}

/// A slice ready to ship.
pub(crate) struct Slice {
    /// Bytes the slave holds once it has it (packed, uncompressed).
    pub held: u64,
    /// What crosses the wire.
    pub wire: Compressed,
}

/// Packed slices recently read, oldest dropped beyond a byte bound.
struct SliceCache {
    map: HashMap<(u64, u8, u32), Arc<Slice>>,
    order: VecDeque<(u64, u8, u32)>,
    bytes: u64,
    limit: u64,
}

impl Default for SliceCache {
    fn default() -> Self {
        SliceCache {
            map: HashMap::new(),
            order: VecDeque::new(),
            bytes: 0,
            limit: 256 << 20,
        }
    }
}

impl SliceCache {
    fn get(&self, k: &(u64, u8, u32)) -> Option<Arc<Slice>> {
        self.map.get(k).cloned()
    }

    fn put(&mut self, k: (u64, u8, u32), v: Arc<Slice>) {
        self.bytes += v.wire.data.len() as u64;
        self.map.insert(k, v);
        self.order.push_back(k);
        while self.bytes > self.limit {
            let Some(old) = self.order.pop_front() else {
                break;
            };
            if let Some(v) = self.map.remove(&old) {
                self.bytes -= v.wire.data.len() as u64;
            }
        }
    }
}
