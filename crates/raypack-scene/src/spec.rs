//! Scene specs: the one string every command takes for a scene (see [`load`]).

use std::path::Path;

use glam::Vec3;

use crate::{Scene, SceneError, generate, gltf_load, obj, raw};

/// The generators and their keys, as `raypack --help` prints them.
pub const GEN_HELP: &str = "\
SCENE is one of:
  PATH.obj | PATH.gltf | PATH.glb   a Wavefront OBJ or glTF 2.0 file
  raw:DIR                           DIR/tris.f32 (+ ray_origins.f32, ray_dirs.f32, meta.json)
                                    as written by shared/peers/scene.py --dump DIR
  gen:NAME[:key=value,...]          a procedural scene, deterministic from its seed:
    gen:cornell[:bunny=SCENE]         the Cornell box (the default scene), 32 triangles;
                                      bunny=SCENE stands SCENE (any spec, e.g. bunny.obj or
                                      a stand-in (gen:sphere:subdiv=4)) on the short block
    gen:sphere[:subdiv=5,radius=1,center=X/Y/Z]
                                      watertight icosphere, 20*4^subdiv triangles (subdiv <= 10)
    gen:plane[:n=100]   (or gen:grid) n x n quad grid in [-0.5,0.5]^2 at y=0, 2n^2 triangles
    gen:terrain[:n=256,seed=0,height=0.1]
                                      the n x n grid as a value-noise heightfield
    gen:soup[:n=10000,seed=0]         n small random triangles in the unit cube
    gen:copies:src=SCENE,n=N|tris=T[,seed=0]
                                      N randomly rotated copies of SCENE (bbox diagonal 1 each)
                                      on a jittered grid, as shared/peers/scene.py --copies N;
                                      tris=T picks the smallest N reaching T triangles.
                                      SCENE with commas goes in parentheses:
                                      src=(gen:sphere:subdiv=3,radius=2)
    gen:instances:src=SCENE,n=N[,seed=0]
                                      N placements of SCENE's mesh (copies' grid, each also
                                      scaled by 0.5..1.5); bench --instanced keeps them as
                                      instances, other commands flatten them
  e.g. gen:sphere:subdiv=7  gen:soup:n=1000000,seed=1  gen:copies:src=bunny.obj,tris=10000000";

/// Loads a scene from a spec and checks it ([`Scene::check`]):
///
/// - a path ending in `.obj`, `.gltf` or `.glb` (any case) — [`obj::load`], [`gltf_load::load`];
/// - `raw:DIR` — [`raw::load`];
/// - `gen:NAME[:key=value,...]` — a generator from [`generate`]; [`GEN_HELP`] lists them.
///
/// Anything else, an unknown generator or key, or a bad value is [`SceneError::BadSpec`].
pub fn load(spec: &str) -> Result<Scene, SceneError> {
    let scene = load_unchecked(spec)?;
    scene.check()?;
    Ok(scene)
}

fn load_unchecked(spec: &str) -> Result<Scene, SceneError> {
    let bad = |reason: String| SceneError::BadSpec {
        spec: spec.to_owned(),
        reason,
    };
    if let Some(dir) = spec.strip_prefix("raw:") {
        if dir.is_empty() {
            return Err(bad("raw: needs a directory, e.g. raw:dumps/bunny".into()));
        }
        return raw::load(Path::new(dir));
    }
    if let Some(rest) = spec.strip_prefix("gen:") {
        return generate_from_spec(spec, rest);
    }
    let path = Path::new(spec);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("obj") => obj::load(path),
        Some("gltf" | "glb") => gltf_load::load(path),
        _ if spec.is_empty() => Err(bad("empty".into())),
        _ if path.is_dir() => Err(bad(format!(
            "a directory; for a raw dump write raw:{spec}, else name the .obj/.gltf/.glb file"
        ))),
        _ => Err(bad(format!(
            "not a .obj, .gltf or .glb path, raw:DIR or gen:NAME ({GENERATORS})"
        ))),
    }
}

/// The generator names error messages list ([`GEN_HELP`] describes each).
const GENERATORS: &str =
    "generators: cornell, sphere, plane, grid, terrain, soup, copies, instances";

/// `key=value` pairs of a gen spec, checked off as they are used so leftovers can be reported.
pub(crate) struct Params<'a> {
    spec: &'a str,
    pairs: Vec<(&'a str, &'a str, bool)>,
}

impl<'a> Params<'a> {
    pub(crate) fn parse(spec: &'a str, text: &'a str) -> Result<Self, SceneError> {
        let mut pairs: Vec<(&str, &str, bool)> = Vec::new();
        for item in split_top_level(text) {
            let item = item.trim();
            if item.is_empty() {
                continue;
            }
            let Some((key, value)) = item.split_once('=') else {
                return Err(bad(spec, format!("'{item}' is not key=value")));
            };
            let (key, value) = (key.trim(), value.trim());
            if pairs.iter().any(|(k, _, _)| *k == key) {
                return Err(bad(spec, format!("key '{key}' given twice")));
            }
            pairs.push((key, strip_parens(value), false));
        }
        Ok(Self { spec, pairs })
    }

    pub(crate) fn raw(&mut self, key: &str) -> Option<&'a str> {
        self.pairs
            .iter_mut()
            .find(|(k, _, _)| *k == key)
            .map(|(_, v, used)| {
                *used = true;
                *v
            })
    }

    pub(crate) fn get<T: std::str::FromStr>(
        &mut self,
        key: &str,
        what: &str,
    ) -> Result<Option<T>, SceneError> {
        match self.raw(key) {
            None => Ok(None),
            Some(v) => v
                .parse()
                .map(Some)
                .map_err(|_| bad(self.spec, format!("{key}={v}: expected {what}"))),
        }
    }

    /// A positive integer key, or `default`.
    pub(crate) fn count(&mut self, key: &str, default: u64) -> Result<u64, SceneError> {
        let v = self
            .get::<u64>(key, "a positive integer")?
            .unwrap_or(default);
        if v == 0 {
            return Err(bad(self.spec, format!("{key} must be at least 1")));
        }
        Ok(v)
    }

    fn count_u32(&mut self, key: &str, default: u32) -> Result<u32, SceneError> {
        let v = self.count(key, u64::from(default))?;
        u32::try_from(v).map_err(|_| bad(self.spec, format!("{key}={v} is too large")))
    }

    pub(crate) fn seed(&mut self) -> Result<u64, SceneError> {
        Ok(self
            .get::<u64>("seed", "a non-negative integer")?
            .unwrap_or(0))
    }

    /// A finite float key, or `default`.
    pub(crate) fn float(&mut self, key: &str, default: f32) -> Result<f32, SceneError> {
        let v = self.get::<f32>(key, "a number")?.unwrap_or(default);
        if !v.is_finite() {
            return Err(bad(self.spec, format!("{key}={v} is not finite")));
        }
        Ok(v)
    }

    /// `X/Y/Z` (or `X,Y,Z` in parentheses).
    fn vec3(&mut self, key: &str, default: Vec3) -> Result<Vec3, SceneError> {
        let Some(v) = self.raw(key) else {
            return Ok(default);
        };
        let parts: Vec<f32> = v
            .split(['/', ','])
            .map(|p| p.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad(self.spec, format!("{key}={v}: expected X/Y/Z numbers")))?;
        match parts[..] {
            [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => Ok(Vec3::new(x, y, z)),
            _ => Err(bad(
                self.spec,
                format!("{key}={v}: expected three finite numbers X/Y/Z"),
            )),
        }
    }

    /// Fails on any key no generator parameter asked for.
    pub(crate) fn finish(self, generator: &str, known: &str) -> Result<(), SceneError> {
        match self.pairs.iter().find(|(_, _, used)| !used) {
            Some((key, _, _)) => Err(bad(
                self.spec,
                format!("unknown key '{key}' for gen:{generator} (keys: {known})"),
            )),
            None => Ok(()),
        }
    }
}

pub(crate) fn bad(spec: &str, reason: String) -> SceneError {
    SceneError::BadSpec {
        spec: spec.to_owned(),
        reason,
    }
}

/// Splits at commas outside parentheses.
pub(crate) fn split_top_level(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut depth, mut start) = (0i32, 0);
    for (i, c) in text.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&text[start..]);
    out
}

fn strip_parens(v: &str) -> &str {
    v.strip_prefix('(')
        .and_then(|v| v.strip_suffix(')'))
        .unwrap_or(v)
}

/// `gen:NAME[:key=value,...]`; `rest` is the spec after `gen:`.
fn generate_from_spec(spec: &str, rest: &str) -> Result<Scene, SceneError> {
    let (name, keys) = rest.split_once(':').unwrap_or((rest, ""));
    if split_top_level(keys)
        .iter()
        .any(|k| k.matches('(').count() != k.matches(')').count())
    {
        return Err(bad(spec, "unbalanced parentheses".into()));
    }
    let mut p = Params::parse(spec, keys)?;
    let mut scene = match name {
        "cornell" => {
            let object = p.raw("bunny");
            p.finish(name, "bunny")?;
            match object {
                // Any error in the object names the object's spec, not this one.
                Some(src) => generate::cornell_with(&load(src)?),
                None => generate::cornell(),
            }
        }
        "sphere" => {
            let subdiv = p
                .get::<u32>("subdiv", "a non-negative integer")?
                .unwrap_or(5);
            if subdiv > generate::MAX_SPHERE_SUBDIV {
                return Err(bad(
                    spec,
                    format!("subdiv={subdiv}: at most {}", generate::MAX_SPHERE_SUBDIV),
                ));
            }
            let radius = p.float("radius", 1.0)?;
            if radius <= 0.0 {
                return Err(bad(spec, format!("radius={radius} must be positive")));
            }
            let center = p.vec3("center", Vec3::ZERO)?;
            p.finish(name, "subdiv, radius, center")?;
            generate::sphere(subdiv, radius, center)
        }
        "plane" | "grid" => {
            let n = p.count_u32("n", 100)?;
            p.finish(name, "n")?;
            generate::plane(n).map_err(|e| respec(e, spec))?
        }
        "terrain" => {
            let n = p.count_u32("n", 256)?;
            let seed = p.seed()?;
            let height = p.float("height", 0.1)?;
            p.finish(name, "n, seed, height")?;
            generate::terrain(n, seed, height).map_err(|e| respec(e, spec))?
        }
        "soup" => {
            let n = p.count_u32("n", 10_000)?;
            let seed = p.seed()?;
            p.finish(name, "n, seed")?;
            generate::soup(n, seed).map_err(|e| respec(e, spec))?
        }
        "copies" => {
            let src = p
                .raw("src")
                .ok_or_else(|| bad(spec, "gen:copies needs src=SCENE".into()))?;
            let n = p.get::<u64>("n", "a positive integer")?;
            let tris = p.get::<u64>("tris", "a positive integer")?;
            let seed = p.seed()?;
            p.finish(name, "src, n, tris, seed")?;
            if src
                .strip_prefix("gen:")
                .is_some_and(|s| s.starts_with("copies"))
            {
                return Err(bad(spec, "src may not itself be gen:copies".into()));
            }
            // Any error in the source names the source, not this spec.
            let source = load(src)?;
            let n = match (n, tris) {
                (Some(_), Some(_)) => return Err(bad(spec, "give n or tris, not both".into())),
                (None, None) => return Err(bad(spec, "gen:copies needs n=N or tris=T".into())),
                (Some(0), None) | (None, Some(0)) => {
                    return Err(bad(spec, "n and tris must be at least 1".into()));
                }
                (Some(n), None) => n,
                (None, Some(t)) => {
                    generate::copies_for_triangles(source.triangle_count(), t) as u64
                }
            };
            let n = usize::try_from(n).map_err(|_| bad(spec, format!("n={n} is too large")))?;
            generate::copies(&source, n, seed).map_err(|e| respec(e, spec))?
        }
        "instances" => crate::instances_gen::from_params(spec, p)?.flatten(),
        "" => {
            return Err(bad(
                spec,
                format!("gen: needs a generator name ({GENERATORS})"),
            ));
        }
        other => {
            return Err(bad(
                spec,
                format!("unknown generator '{other}' ({GENERATORS})"),
            ));
        }
    };
    scene.name = spec.to_owned();
    Ok(scene)
}

/// Re-labels a generator's BadSpec with the full spec the user wrote.
fn respec(e: SceneError, spec: &str) -> SceneError {
    match e {
        SceneError::BadSpec { reason, .. } => SceneError::BadSpec {
            spec: spec.to_owned(),
            reason,
        },
        other => other,
    }
}
