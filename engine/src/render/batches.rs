//! [`PrepareSet::Batches`](super::PrepareSet::Batches): instanced draws —
//! the frame's objects grouped by mesh (and, in the lit pass, by pipeline
//! variant), one draw per group per pass: the objects in view for the lit
//! pass, the casters in or near each shadow layer's box for that layer. Each
//! group's instances are a run of object slots in one instance-rate vertex
//! buffer (`@location(2) slot`). The groups are rebuilt only when what they
//! are made of changed — every pass's when the lit pass's did
//! ([`DrawList::lit_changed`]), only the shadow layers' when only theirs did
//! ([`DrawList::shadows_changed`], [`PreparedLights::layers_changed`]: say,
//! a caster entered a light's box whose batches do not hold it; they hold
//! every caster near the box, [`ShadowBatched`]) — by bucketing: the few distinct
//! keys are found and ordered, each item's slot appended to its key's run in
//! the draw list's order, with no sort over the items. Under
//! [`DrawOrder::FrontToBack`] each batch's instances are then ordered
//! nearest first for its pass ([`super::draw_order`]): on a rebuild, and
//! again when the pass's view direction has turned. A few items are
//! grouped a pass a task, side by side; many, in parts on the engine's
//! pool, pass after pass; every pass's batches are ordered together, each
//! large one in parts. Every frame, each
//! pass's exact spheres that nearer exact spheres hide are then culled
//! ([`super::occlusion`]): by default the batches plan the test for the GPU
//! ([`Batches::gpu_plan`], recorded by `gpu_occlusion`), which flags the
//! hidden spheres' instance slots in place; with [`OcclusionDevice::Cpu`]
//! they are left out of the instances uploaded.

use bevy_ecs::prelude::*;

use super::bindings;
use super::context::GpuContext;
use super::data::{RenderSettings, Work};
use super::draw_list::{DrawItem, DrawList, MeshKey, ShadowBatched};
use super::draw_order::{self, DrawOrder, OrderScratch};
use super::exact;
use super::gpu_types::{GpuCullView, GpuInstance, INSTANCE_STRIDE};
use super::lights::PreparedLights;
use super::meshes::MeshCache;
use super::objects::ObjectBuffer;
use super::occlusion::{self, CullView, Culler, OcclusionCulling, OcclusionDevice, ShadowBias};
use super::packed::PackedDraws;
use super::parallel;
use super::upload::DirtyUpload;
use super::view::PreparedView;
use crate::core::components::ShadowSettings;

/// One instanced draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Batch {
    /// The mesh all its instances share.
    pub mesh: MeshKey,
    /// Lit pass: whether it takes the ripple variant (always false in shadow passes).
    pub ripple: bool,
    /// First instance in the instance buffer.
    pub first: u32,
    /// Instances.
    pub count: u32,
}

/// This frame's draws, per pass, and the instance buffer they read.
#[derive(Resource)]
pub struct Batches {
    /// The lit pass's draws, ordered by (variant, mesh): this frame's, with
    /// the exact spheres that nearer ones hide left out ([`super::occlusion`]).
    pub lit: Vec<Batch>,
    /// Per shadow layer, its draws, ordered by mesh; culled the same way.
    pub shadow: Vec<Vec<Batch>>,
    /// Object slots of every drawn batch, back to back.
    pub instances: DirtyUpload<GpuInstance>,
    /// The batches as built and ordered, before culling, over `slots`.
    built_lit: Vec<Batch>,
    built_shadow: Vec<Vec<Batch>>,
    slots: Vec<GpuInstance>,
    /// The culled batches' slots, when this frame culled.
    drawn: Vec<GpuInstance>,
    /// Whether the instance buffer holds `drawn` (else `slots`).
    uploaded_drawn: bool,
    /// How the instances are ordered now.
    ordered: DrawOrder,
    /// Per pass (the lit pass, then each shadow layer), the view direction
    /// its batches were last ordered along.
    directions: Vec<glam::Vec3>,
    /// Per pass ordered this frame, each slot's key ([`depths_by_slot`]).
    depths: Vec<Vec<f32>>,
    /// The ordering's memory.
    scratch: OrderScratch,
    culler: Culler,
    /// Per pass, the frames it goes untested after a test that hid fewer
    /// than [`occlusion::MIN_HIDDEN`] of its exact spheres.
    resting: Vec<u32>,
    /// This frame's occlusion test on the GPU ([`OcclusionDevice::Gpu`]),
    /// for `gpu_occlusion` to record; empty when no pass is culled there.
    pub gpu_plan: GpuCullPlan,
    /// The passes whose instances the GPU flagged last frame: a pass that
    /// stops being culled there needs its slots uploaded clean.
    gpu_flagged: Vec<usize>,
}

/// The passes the GPU tests this frame.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct GpuCullPlan {
    /// One view per culled pass, its runs over the built instances.
    pub views: Vec<GpuCullView>,
    /// Each view's pass: 0 the lit pass, 1 + k shadow layer k.
    pub passes: Vec<usize>,
    /// Words of the tiles buffer the views use (the counters included).
    pub words: u32,
    /// Words of the compaction's block sums the views use: one per
    /// [`PACK_BLOCK`] instances of each run, rounded up.
    pub blocks: u32,
}

/// Instances per block of the GPU's compaction (`PACK_BLOCK` in `cull.wgsl`).
pub const PACK_BLOCK: u32 = 256;

/// Words at the start of the GPU's tiles buffer that count each view's
/// hidden spheres (at least one per pass: the lit pass and every shadow layer).
pub const GPU_COUNTERS: u32 = 16;
const _: () = assert!(GPU_COUNTERS as usize > crate::core::limits::MAX_SHADOW_LIGHTS);

impl Batches {
    /// An empty set with a small instance buffer.
    pub fn new(ctx: &GpuContext) -> Self {
        Self {
            lit: Vec::new(),
            shadow: Vec::new(),
            // STORAGE: the GPU's occlusion test flags hidden spheres in place.
            instances: DirtyUpload::new(
                ctx,
                "instance slots",
                wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                256,
            ),
            built_lit: Vec::new(),
            built_shadow: Vec::new(),
            slots: Vec::new(),
            drawn: Vec::new(),
            uploaded_drawn: false,
            ordered: DrawOrder::AsListed,
            directions: Vec::new(),
            depths: Vec::new(),
            resting: Vec::new(),
            scratch: OrderScratch::default(),
            culler: Culler::default(),
            gpu_plan: GpuCullPlan::default(),
            gpu_flagged: Vec::new(),
        }
    }

    /// The object slots of every drawn batch, back to back, as last
    /// uploaded: batch `b`'s are `instance_slots()[b.first..b.first + b.count]`.
    pub fn instance_slots(&self) -> &[GpuInstance] {
        if self.uploaded_drawn { &self.drawn } else { &self.slots }
    }
}

/// Appends one batch per distinct key of the `items` that `select` gives
/// one, in the keys' order, each holding its items' slots in the order the
/// items come. No sort over the items: the distinct keys (a handful:
/// meshes and variants) are found by a short search that remembers the
/// last hit. Many items are grouped in parts across the engine's pool
/// ([`draw_order::PART`] each, at most one a thread): each part counts its
/// items of each key, the counts cut each batch into one run per part in
/// the parts' order, and each part fills its runs.
fn group<K: Copy + Ord + Send + Sync>(
    items: &[DrawItem],
    select: impl Fn(&DrawItem) -> Option<K> + Sync,
    batch: impl Fn(K) -> (MeshKey, bool),
    slots: &mut Vec<GpuInstance>,
    out: &mut Vec<Batch>,
) {
    let parts = (items.len() / draw_order::PART).clamp(1, crate::fork_join::global().threads());
    let size = items.len().div_ceil(parts).max(1);
    // Where key `key` is in `keys`, trying `last` (the last hit) first.
    fn find<K: PartialEq, V>(keys: &[(K, V)], key: K, last: &mut usize) -> Option<usize> {
        if keys.get(*last).is_none_or(|(k, _)| *k != key) {
            *last = keys.iter().position(|(k, _)| *k == key)?;
        }
        Some(*last)
    }
    let counts = parallel::map_passes(items.chunks(size), |items| {
        let mut counts: Vec<(K, u32)> = Vec::new();
        let mut last = 0;
        for key in items.iter().filter_map(&select) {
            match find(&counts, key, &mut last) {
                Some(i) => counts[i].1 += 1,
                None => counts.push((key, 1)),
            }
        }
        counts
    });
    let mut keys: Vec<K> = counts.iter().flat_map(|part| part.iter().map(|(k, _)| *k)).collect();
    keys.sort_unstable();
    keys.dedup();
    let count_of = |part: &[(K, u32)], key: K| part.iter().find(|(k, _)| *k == key).map_or(0, |(_, c)| *c);
    let base = slots.len();
    let total: u32 = counts.iter().flatten().map(|(_, c)| c).sum();
    slots.resize(base + total as usize, 0);
    // Each part's runs, key by key: the batches' slots cut in order.
    let mut runs: Vec<Vec<(K, &mut [GpuInstance])>> = (0..counts.len()).map(|_| Vec::new()).collect();
    let mut rest = &mut slots[base..];
    let mut first = base as u32;
    for key in keys {
        let mut count = 0;
        for (part, part_runs) in counts.iter().zip(&mut runs) {
            let (run, after) = std::mem::take(&mut rest).split_at_mut(count_of(part, key) as usize);
            rest = after;
            count += run.len() as u32;
            part_runs.push((key, run));
        }
        let (mesh, ripple) = batch(key);
        out.push(Batch {
            mesh,
            ripple,
            first,
            count,
        });
        first += count;
    }
    parallel::map_passes(items.chunks(size).zip(runs), |(items, mut runs)| {
        let mut filled = vec![0usize; runs.len()];
        let mut last = 0;
        for item in items {
            let Some(key) = select(item) else { continue };
            if let Some(i) = find(&runs, key, &mut last) {
                runs[i].1[filled[i]] = item.slot;
                filled[i] += 1;
            }
        }
    });
}

/// What [`prepare_batches`] reads besides the draw list and the lights.
#[derive(bevy_ecs::system::SystemParam)]
pub struct BatchInputs<'w> {
    ctx: Res<'w, GpuContext>,
    settings: Res<'w, RenderSettings>,
    order: Res<'w, DrawOrder>,
    occlusion: Res<'w, OcclusionCulling>,
    device: Res<'w, OcclusionDevice>,
    shadow: Res<'w, ShadowSettings>,
    view: Res<'w, PreparedView>,
}

/// Groups the draw list into batches for the lit pass (objects in view) and
/// each shadow layer (casters inside its box; every caster when nothing is
/// skipped), when what they are made of changed; orders them front to back
/// when asked (nearest first per pass, [`super::draw_order`]); culls,
/// every frame, the exact spheres each pass's nearer exact spheres hide
/// (unless [`OcclusionCulling::Off`] or nothing is skipped): plans the GPU's
/// test, or on the CPU leaves them out; and uploads the instance slots when
/// they differ from the last upload, or hold flags the GPU set in a pass it
/// no longer tests.
pub fn prepare_batches(
    inputs: BatchInputs,
    draws: Res<DrawList>,
    lights: Res<PreparedLights>,
    mut batches: ResMut<Batches>,
    mut batched: ResMut<ShadowBatched>,
    mut work: MessageWriter<Work>,
) {
    let BatchInputs {
        ctx,
        settings,
        order,
        occlusion,
        device,
        shadow,
        view,
    } = inputs;
    let batches = &mut *batches;
    let forced = settings.skip.forced();
    let layers = &lights.shadow_layers;
    // The lit pass's batches come first in the slots: when they change,
    // every pass is rebuilt; when only the shadow layers' do (a caster
    // entered or left a light's box), only theirs, after the lit ones.
    let rebuild_lit = forced || draws.lit_changed || batches.ordered != *order;
    let rebuild_shadows =
        rebuild_lit || draws.shadows_changed || lights.layers_changed || batches.built_shadow.len() != layers.len();
    let mut slots = std::mem::take(&mut batches.slots);
    let mut built_passes = 0;
    if rebuild_shadows {
        let first_pass = if rebuild_lit { 0 } else { 1 };
        let lit_end = batches.built_lit.last().map_or(0, |b| (b.first + b.count) as usize);
        slots.truncate(if rebuild_lit { 0 } else { lit_end });
        // Each pass's batches on its own task: the lit pass's from the
        // items in view, each layer's from the casters its box holds.
        let build = |pass: usize| {
            let (mut slots, mut out) = (Vec::new(), Vec::new());
            let items = &draws.items;
            if pass == 0 {
                let lit = |d: &DrawItem| d.in_view.then_some((d.ripple, d.mesh));
                group(items, lit, |(ripple, mesh)| (mesh, ripple), &mut slots, &mut out);
            } else {
                let bit = layers[pass - 1].light_bit;
                let held = |d: &DrawItem| (d.casts_shadow && (forced || d.near_boxes & bit != 0)).then_some(d.mesh);
                group(items, held, |mesh| (mesh, false), &mut slots, &mut out);
            }
            (slots, out)
        };
        // Many items: one pass after another, each grouped across the
        // pool; else the passes side by side, one task each.
        let passes = first_pass..1 + layers.len();
        let built: Vec<_> = if draws.items.len() >= 2 * draw_order::PART {
            passes.map(build).collect()
        } else {
            parallel::map_passes(passes, build)
        };
        built_passes = built.len() as u32;
        batches.built_shadow.resize_with(layers.len(), Vec::new);
        for (pass, (pass_slots, mut pass_batches)) in (first_pass..).zip(built) {
            let base = slots.len() as u32;
            for b in &mut pass_batches {
                b.first += base;
            }
            slots.extend_from_slice(&pass_slots);
            if pass == 0 {
                batches.built_lit = pass_batches;
            } else {
                batches.built_shadow[pass - 1] = pass_batches;
            }
        }
        // What the layers' batches now hold, by slot, for the objects step
        // to tell the next caster that enters a box it is not batched for.
        let every = if forced { u16::MAX } else { 0 };
        batched.bits.clear();
        batched
            .bits
            .resize(draws.items.last().map_or(0, |d| d.slot as usize + 1), 0);
        for d in draws.items.iter().filter(|d| d.casts_shadow) {
            batched.bits[d.slot as usize] = d.near_boxes | every;
        }
        batches.ordered = *order;
        // Passes rebuilt are ordered again.
        batches.directions.truncate(first_pass);
    }
    let mut ordered = 0;
    if *order == DrawOrder::FrontToBack {
        let passes = std::iter::once(view.clip_from_world).chain(layers.iter().map(|l| l.clip_from_world));
        let directions: Vec<glam::Vec3> = passes.map(|m| draw_order::view_direction(&m)).collect();
        ordered = order_batches(batches, &draws, &directions, &mut slots);
    }
    let reordered = ordered > 0;
    let rebuild = rebuild_shadows;
    let mut done = Work {
        batches_built: built_passes,
        passes_ordered: ordered,
        ..Work::default()
    };
    let culling = *occlusion != OcclusionCulling::Off && !forced;
    let views = culling.then(|| {
        let eye = view
            .camera
            .map_or_else(crate::core::scene::default_camera, |(_, c)| c)
            .eye;
        let max_side = ctx.device.limits().max_texture_dimension_2d;
        let lit = (*occlusion == OcclusionCulling::Everywhere)
            .then(|| CullView::perspective(view.clip_from_world, eye))
            .flatten();
        let bias = |texels: u32| ShadowBias {
            constant: shadow.constant_bias as f32,
            slope: shadow.slope_bias,
            texels: texels.min(max_side),
        };
        let maps = layers
            .iter()
            .map(|l| CullView::orthographic(l.map_from_world, bias(l.texels)));
        std::iter::once(lit).chain(maps).collect::<Vec<_>>()
    });
    let on_gpu = *device == OcclusionDevice::Gpu && ctx.supports_compute();
    batches.gpu_plan = GpuCullPlan::default();
    let culled = match views {
        Some(views) if on_gpu => {
            plan_gpu(batches, &draws, &views, &slots);
            false
        }
        Some(views) => cull_batches(batches, &draws, &views, &slots, &mut done),
        None => false,
    };
    // Flags the GPU set in a pass it no longer tests would hide its spheres.
    let plan = &batches.gpu_plan.passes;
    let stale = batches.gpu_flagged.iter().any(|p| !plan.contains(p));
    batches.gpu_flagged.clone_from(plan);
    if culled {
        batches
            .instances
            .write(&ctx, &batches.drawn, forced || stale)
            .send(&mut work);
    } else {
        batches.lit.clone_from(&batches.built_lit);
        batches.shadow.clone_from(&batches.built_shadow);
        if rebuild || reordered || batches.uploaded_drawn || stale {
            batches.instances.write(&ctx, &slots, forced || stale).send(&mut work);
        }
    }
    batches.uploaded_drawn = culled;
    batches.slots = slots;
    done.send(&mut work);
}

/// Builds this frame's drawn batches (`lit`, `shadow`) and their slots
/// (`drawn`) from the built ones over `slots`, each pass's exact spheres
/// culled by its view (`views`: the lit pass's, then each shadow layer's;
/// `None` for a pass that is not culled), counting what was left out into
/// `done`. Returns false, having built nothing, when no pass has
/// [`occlusion::MIN_SPHERES`] exact spheres to cull.
fn cull_batches(
    batches: &mut Batches,
    draws: &DrawList,
    views: &[Option<CullView>],
    slots: &[GpuInstance],
    done: &mut Work,
) -> bool {
    let exact_in = |pass: &[Batch]| -> usize {
        pass.iter()
            .filter(|b| b.mesh == MeshKey::SphereExact)
            .map(|b| b.count as usize)
            .sum()
    };
    // A pass whose last test hid too few waits before it is tested again.
    batches.resting.resize(views.len(), 0);
    let passes = std::iter::once(&batches.built_lit).chain(batches.built_shadow.iter());
    let worth = passes
        .zip(views)
        .zip(batches.resting.iter_mut())
        .map(|((pass, view), resting)| {
            let due = *resting == 0;
            *resting = resting.saturating_sub(1);
            due && view.is_some() && exact_in(pass) >= occlusion::MIN_SPHERES
        })
        .collect::<Vec<bool>>();
    if !worth.contains(&true) {
        return false;
    }
    // A slot's sphere, from this frame's draw list (in slot order).
    let bounds = |slot: u32| {
        let item = draws.items.get(slot as usize).filter(|d| d.slot == slot)?;
        (item.mesh == MeshKey::SphereExact).then(|| item.centre.extend(item.radius))
    };
    let Batches {
        lit,
        shadow,
        built_lit,
        built_shadow,
        drawn,
        culler,
        resting,
        ..
    } = batches;
    drawn.clear();
    shadow.resize_with(built_shadow.len(), Vec::new);
    let outs = std::iter::once(lit).chain(shadow.iter_mut());
    let built = std::iter::once(&*built_lit).chain(built_shadow.iter());
    let passes = outs.zip(built).zip(views).zip(&worth).zip(resting.iter_mut());
    for ((((out, pass), view), worth), resting) in passes {
        out.clear();
        let run = |b: &Batch| &slots[b.first as usize..(b.first + b.count) as usize];
        let exact: Vec<&[GpuInstance]> = pass
            .iter()
            .filter(|b| b.mesh == MeshKey::SphereExact)
            .map(run)
            .collect();
        let mut kept = match (view, worth) {
            (Some(view), true) => {
                let kept = culler.cull(view, &exact, &bounds);
                let all: usize = exact.iter().map(|r| r.len()).sum();
                let shown: usize = kept.iter().map(Vec::len).sum();
                if ((all - shown) as f32) < occlusion::MIN_HIDDEN * all as f32 {
                    *resting = occlusion::REST_FRAMES;
                }
                kept.into_iter()
            }
            _ => exact.iter().map(|r| r.to_vec()).collect::<Vec<_>>().into_iter(),
        };
        for b in pass {
            let first = drawn.len() as u32;
            if b.mesh == MeshKey::SphereExact {
                let visible = kept.next().unwrap_or_default();
                done.occluded += b.count - visible.len() as u32;
                drawn.extend_from_slice(&visible);
            } else {
                drawn.extend_from_slice(run(b));
            }
            out.push(Batch {
                first,
                count: drawn.len() as u32 - first,
                ..*b
            });
        }
    }
    true
}

/// Plans this frame's occlusion test on the GPU ([`Batches::gpu_plan`]):
/// each pass with a view (`views`: the lit pass's, then each shadow
/// layer's) and [`occlusion::MIN_SPHERES`] exact spheres or more gets its
/// grid fitted to a sample of them and the runs of its exact batches (at
/// most two: the lit pass's ripple and plain variants). The batches stay as
/// built; the GPU flags the hidden spheres' slots in place.
fn plan_gpu(batches: &mut Batches, draws: &DrawList, views: &[Option<CullView>], slots: &[GpuInstance]) {
    let bounds = |slot: u32| {
        let item = draws.items.get(slot as usize).filter(|d| d.slot == slot)?;
        (item.mesh == MeshKey::SphereExact).then(|| item.centre.extend(item.radius))
    };
    let passes = std::iter::once(&batches.built_lit).chain(batches.built_shadow.iter());
    batches.gpu_plan = plan(passes, views, slots, bounds);
}

/// [`plan_gpu`]'s plan over each pass's built batches (`passes`, beside
/// `views`), whose slots index `slots`; `bounds(slot)` is a slot's sphere.
fn plan<'a>(
    passes: impl Iterator<Item = &'a Vec<Batch>>,
    views: &[Option<CullView>],
    slots: &[GpuInstance],
    bounds: impl Fn(u32) -> Option<glam::Vec4>,
) -> GpuCullPlan {
    let mut plan = GpuCullPlan {
        words: GPU_COUNTERS,
        ..GpuCullPlan::default()
    };
    for (pass, (built, view)) in passes.zip(views).enumerate() {
        let Some(view) = view else { continue };
        let runs: Vec<(u32, u32)> = built
            .iter()
            .filter(|b| b.mesh == MeshKey::SphereExact && b.count > 0)
            .map(|b| (b.first, b.count))
            .collect();
        let exact: u32 = runs.iter().map(|r| r.1).sum();
        if runs.len() > 2 || (exact as usize) < occlusion::MIN_SPHERES {
            continue;
        }
        let instances = runs
            .iter()
            .flat_map(|&(first, count)| &slots[first as usize..(first + count) as usize]);
        let step = (exact as usize / 64).max(1);
        let view = view.fitted(instances.step_by(step).filter_map(|&s| bounds(s)));
        let (columns, rows) = view.grid();
        let pair = [
            runs.first().copied().unwrap_or_default(),
            runs.get(1).copied().unwrap_or_default(),
        ];
        plan.views.push(view.gpu(plan.words, plan.blocks, pair));
        plan.passes.push(pass);
        plan.words += columns * rows;
        plan.blocks += pair.iter().map(|r| r.1.div_ceil(PACK_BLOCK)).sum::<u32>();
    }
    if plan.views.is_empty() {
        plan.words = 0;
    }
    plan
}

/// Orders the instances of each pass's batches nearest first along its
/// view direction (`directions`: the lit pass's, then each shadow layer's)
/// where the batches were just rebuilt or the direction has turned past
/// [`draw_order::REORDER_COS`] since they were last ordered; the key is a
/// bounding sphere's nearest depth, from this frame's draw list. Returns
/// how many passes were ordered.
fn order_batches(batches: &mut Batches, draws: &DrawList, directions: &[glam::Vec3], slots: &mut [GpuInstance]) -> u32 {
    let stale = turned_passes(&mut batches.directions, directions);
    if !stale.contains(&true) {
        return 0;
    }
    // Each stale pass's keys by slot, read in the draw list's order; the
    // ordering then looks up a key by slot in them, not in the items.
    let turned: Vec<glam::Vec3> = directions
        .iter()
        .zip(&stale)
        .filter(|(_, s)| **s)
        .map(|(d, _)| *d)
        .collect();
    depths_by_slot(&mut batches.depths, draws, &turned);
    // Each stale pass's batches of two or more, every one a run.
    let mut runs = Vec::new();
    let mut rest = &mut slots[..];
    let mut offset = 0usize;
    let mut keys = batches.depths.iter();
    let passes = std::iter::once(&batches.built_lit).chain(batches.built_shadow.iter());
    for (pass_batches, stale) in passes.zip(&stale) {
        let pass_keys = if *stale { keys.next() } else { None };
        let (Some(pass_keys), Some(first), Some(last)) = (pass_keys, pass_batches.first(), pass_batches.last()) else {
            continue;
        };
        let (start, end) = (first.first as usize, (last.first + last.count) as usize);
        let (_, after) = std::mem::take(&mut rest).split_at_mut(start - offset);
        let (mut pass_slots, after) = after.split_at_mut(end - start);
        rest = after;
        offset = end;
        // Batches lie back to back in the pass's run of slots.
        for b in pass_batches {
            let (run, more) = std::mem::take(&mut pass_slots).split_at_mut(b.count as usize);
            pass_slots = more;
            if run.len() > 1 {
                runs.push(draw_order::Run {
                    slots: run,
                    keys: pass_keys,
                });
            }
        }
    }
    draw_order::order_runs(runs, &mut batches.scratch);
    turned.len() as u32
}

/// For each of `directions`, every slot's key along it (its bounding
/// sphere's nearest depth, `direction · centre − radius`), by slot, into
/// `depths` (a slot with no item: NaN). When every slot is drawn the draw
/// list is indexed by slot and is read in parallel chunks; else item by
/// item, on this thread.
fn depths_by_slot(depths: &mut Vec<Vec<f32>>, draws: &DrawList, directions: &[glam::Vec3]) {
    let items = &draws.items;
    let slots = items.last().map_or(0, |d| d.slot as usize + 1);
    depths.resize_with(directions.len(), Vec::new);
    for d in depths.iter_mut() {
        d.clear();
        d.resize(slots, f32::NAN);
    }
    let key = |direction: &glam::Vec3, d: &DrawItem| direction.dot(d.centre) - d.radius;
    if slots != items.len() {
        for item in items {
            for (depth, direction) in depths.iter_mut().zip(directions) {
                depth[item.slot as usize] = key(direction, item);
            }
        }
        return;
    }
    let mut columns: Vec<_> = depths.iter_mut().map(|d| d.chunks_mut(draw_order::PART)).collect();
    let jobs: Vec<(&[DrawItem], Vec<&mut [f32]>)> = items
        .chunks(draw_order::PART)
        .map(|chunk| (chunk, columns.iter_mut().filter_map(Iterator::next).collect()))
        .collect();
    parallel::map_passes(jobs, |(chunk, mut columns)| {
        for (column, direction) in columns.iter_mut().zip(directions) {
            for (depth, item) in column.iter_mut().zip(chunk) {
                *depth = key(direction, item);
            }
        }
    });
}

/// Which passes are to be ordered again: those with no direction kept
/// (just rebuilt) and those whose view direction (`now`, the lit pass's
/// then each shadow layer's) has turned past [`draw_order::REORDER_COS`]
/// from the one `kept` when they were last ordered. Only those take their
/// new direction: a pass that has not turned far enough keeps counting
/// from where it was ordered, however often the others are.
fn turned_passes(kept: &mut Vec<glam::Vec3>, now: &[glam::Vec3]) -> Vec<bool> {
    let stale: Vec<bool> = now
        .iter()
        .enumerate()
        .map(|(pass, d)| kept.get(pass).is_none_or(|old| old.dot(*d) < draw_order::REORDER_COS))
        .collect();
    kept.resize(now.len(), glam::Vec3::ZERO);
    for ((kept, now), stale) in kept.iter_mut().zip(now).zip(&stale) {
        if *stale {
            *kept = *now;
        }
    }
    stale
}

/// What a pass records instanced draws from: the frame's batches, the
/// meshes and the objects' bind group (group 1).
#[derive(bevy_ecs::system::SystemParam)]
pub struct InstancedDraws<'w> {
    /// This frame's batches and their instance buffer.
    pub batches: Res<'w, Batches>,
    /// The meshes the batches name.
    pub meshes: Res<'w, MeshCache>,
    /// The objects storage buffer the instances index.
    pub objects: Res<'w, ObjectBuffer>,
    /// The device, whose shader features pick the exact spheres' polygon.
    pub ctx: Res<'w, GpuContext>,
    /// The runs the GPU's occlusion test packed, drawn indirectly.
    pub packed: Option<Res<'w, PackedDraws>>,
}

impl InstancedDraws<'_> {
    /// Binds the objects (group 1) and records the meshes of `batches` as one
    /// instanced draw each (the mesh pipeline and group 0 already set; exact
    /// spheres, which have no mesh, are left to [`Self::draw_exact`]),
    /// counted into `work`.
    pub fn draw<'b>(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        batches: impl IntoIterator<Item = &'b Batch>,
        work: &mut Work,
    ) {
        pass.set_bind_group(bindings::group::OBJECT, &self.objects.bind_group, &[]);
        for batch in batches {
            self.draw_one(pass, batch, work);
        }
    }

    /// Binds the objects (group 1) and records the exact spheres of
    /// `batches`, pass `index`'s (those of [`MeshKey::SphereExact`]; the
    /// others are skipped), as one instanced draw of their polygons
    /// ([`exact::sides`]) each, counted into `work`: indirect, over the
    /// unhidden slots, where the GPU's test packed the run this frame. The
    /// exact-sphere pipeline and group 0 are already set.
    pub fn draw_exact<'b>(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        index: usize,
        batches: impl IntoIterator<Item = &'b Batch>,
        work: &mut Work,
    ) {
        pass.set_bind_group(bindings::group::OBJECT, &self.objects.bind_group, &[]);
        let sides = exact::sides(self.ctx.shader_features());
        for batch in batches.into_iter().filter(|b| b.mesh == MeshKey::SphereExact) {
            if let Some(packed) = self.packed.as_deref()
                && let Some((slots, at)) = packed.draw_of(index, batch.first, batch.count)
            {
                pass.set_vertex_buffer(1, slots);
                pass.draw_indirect(packed.draw_args(), at);
            } else {
                pass.set_vertex_buffer(1, self.instance_slice(batch));
                pass.draw(0..exact::vertices(sides), 0..batch.count);
            }
            work.draws += 1;
            work.instances += batch.count;
            work.triangles += u64::from(sides - 2) * u64::from(batch.count);
        }
    }

    fn instance_slice(&self, batch: &Batch) -> wgpu::BufferSlice<'_> {
        let start = u64::from(batch.first) * INSTANCE_STRIDE;
        let end = start + u64::from(batch.count) * INSTANCE_STRIDE;
        self.batches.instances.buffer().slice(start..end)
    }

    fn draw_one(&self, pass: &mut wgpu::RenderPass<'_>, batch: &Batch, work: &mut Work) {
        let Some(mesh) = self.meshes.get(&batch.mesh) else {
            return;
        };
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        pass.set_vertex_buffer(1, self.instance_slice(batch));
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..mesh.index_count, 0, 0..batch.count);
        work.draws += 1;
        work.instances += batch.count;
        work.triangles += u64::from(mesh.index_count / 3) * u64::from(batch.count);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::math::look_at;

    #[test]
    fn a_slowly_turning_pass_is_ordered_once_it_has_turned_far_enough_however_often_others_are() {
        // Pass 0 turns 2° a frame, pass 1 turns 6°: pass 1 is ordered every
        // frame, pass 0 once its 2° steps add up past the threshold (about
        // 5°), on the third frame, and not before.
        let at = |deg: f32| glam::Vec3::new(deg.to_radians().sin(), 0.0, deg.to_radians().cos());
        let mut kept = Vec::new();
        assert_eq!(
            turned_passes(&mut kept, &[at(0.0), at(0.0)]),
            [true, true],
            "nothing kept yet"
        );
        let frames: Vec<Vec<bool>> = (1..=6)
            .map(|f| turned_passes(&mut kept, &[at(2.0 * f as f32), at(6.0 * f as f32)]))
            .collect();
        let pass0: Vec<bool> = frames.iter().map(|f| f[0]).collect();
        assert_eq!(pass0, [false, false, true, false, false, true]);
        assert!(frames.iter().all(|f| f[1]));
        // A pass rebuilt (its direction dropped) is ordered at once.
        kept.truncate(1);
        assert_eq!(turned_passes(&mut kept, &[at(12.5), at(36.0)]), [false, true]);
    }

    fn sphere(bands: u32) -> MeshKey {
        MeshKey::Sphere { lat: bands, lon: bands }
    }

    fn item(slot: u32, ripple: bool, mesh: MeshKey) -> DrawItem {
        DrawItem {
            mesh,
            slot,
            ripple,
            casts_shadow: true,
            in_view: true,
            boxes: 0,
            near_boxes: 0,
            centre: glam::Vec3::ZERO,
            radius: 1.0,
            entity: Entity::PLACEHOLDER,
        }
    }

    #[test]
    fn equal_keys_become_one_batch_each_in_key_order_with_slots_in_item_order() {
        // Unsorted, interleaved keys, one item not selected: a bucket per
        // key, keys ordered, each key's slots in the order the items came.
        let items = [
            item(2, true, sphere(16)),
            item(4, false, sphere(8)),
            item(1, false, sphere(16)),
            item(6, true, MeshKey::SphereExact),
            item(9, false, sphere(8)),
            item(3, true, sphere(16)),
            item(0, false, sphere(8)),
        ];
        let select = |d: &DrawItem| d.mesh.has_mesh().then_some((d.ripple, d.mesh));
        let (mut slots, mut out) = (vec![7], Vec::new());
        group(&items, select, |(ripple, mesh)| (mesh, ripple), &mut slots, &mut out);
        assert_eq!(slots, [7, 4, 9, 0, 1, 2, 3]);
        let spans: Vec<_> = out.iter().map(|b| (b.mesh, b.first, b.count, b.ripple)).collect();
        assert_eq!(
            spans,
            [
                (sphere(8), 1, 3, false),
                (sphere(16), 4, 1, false),
                (sphere(16), 5, 2, true)
            ]
        );
    }

    #[test]
    fn many_items_grouped_in_parts_keep_the_item_order_within_each_batch() {
        // Enough items for several parts: four keys spread over all of
        // them, every fifth item left out. Each batch must list its slots
        // exactly as a filter over the items in their order does.
        let keys = [sphere(8), sphere(16), MeshKey::SphereExact, sphere(32)];
        let n = 5 * draw_order::PART as u32 + 123;
        let items: Vec<DrawItem> = (0..n)
            .map(|i| {
                item(
                    n - 1 - i,
                    false,
                    keys[(i.wrapping_mul(2_654_435_761) >> 7) as usize % 4],
                )
            })
            .collect();
        let select = |d: &DrawItem| (!d.slot.is_multiple_of(5)).then_some(d.mesh);
        let (mut slots, mut out) = (Vec::new(), Vec::new());
        group(&items, select, |mesh| (mesh, false), &mut slots, &mut out);
        let mut ordered = keys.to_vec();
        ordered.sort_unstable();
        assert_eq!(out.iter().map(|b| b.mesh).collect::<Vec<_>>(), ordered);
        for b in &out {
            let expected: Vec<u32> = items
                .iter()
                .filter(|d| d.mesh == b.mesh && !d.slot.is_multiple_of(5))
                .map(|d| d.slot)
                .collect();
            assert_eq!(
                &slots[b.first as usize..(b.first + b.count) as usize],
                expected,
                "{:?}",
                b.mesh
            );
        }
        assert_eq!(slots.len(), items.iter().filter(|d| !d.slot.is_multiple_of(5)).count());
    }

    #[test]
    fn the_gpu_plan_takes_each_culled_pass_with_enough_exact_spheres_and_packs_their_grids() {
        let exact = |first, count, ripple| Batch {
            mesh: MeshKey::SphereExact,
            ripple,
            first,
            count,
        };
        let mesh = |first, count| Batch {
            mesh: sphere(16),
            ripple: false,
            first,
            count,
        };
        // Slots 0..300 are exact spheres on a line in front of the camera;
        // the lit pass has a mesh batch and both variants, layer 0 too few
        // exact spheres, layer 1 enough, layer 2 no view.
        let lit = vec![mesh(0, 5), exact(5, 100, false), exact(105, 50, true)];
        let few = vec![exact(155, occlusion::MIN_SPHERES as u32 - 1, false)];
        let enough = vec![exact(200, 100, false)];
        let unviewed = vec![exact(0, 300, false)];
        let passes = [lit, few, enough, unviewed];
        let slots: Vec<GpuInstance> = (0..300).collect();
        let bounds = |s: u32| Some(glam::Vec3::new(s as f32 * 0.01 - 1.5, 0.0, 0.0).extend(0.05));
        let clip = glam::camera::rh::proj::directx::perspective(0.8, 16.0 / 9.0, 0.1, 100.0)
            * look_at(glam::Vec3::new(0.0, 0.0, -10.0), glam::Vec3::ZERO, glam::Vec3::Y);
        let view = CullView::perspective(clip, glam::Vec3::new(0.0, 0.0, -10.0));
        assert!(view.is_some());
        let views = [view, view, view, None];
        let p = plan(passes.iter(), &views, &slots, bounds);
        assert_eq!(p.passes, [0, 2], "the lit pass and layer 1");
        let (a, b) = (p.views[0], p.views[1]);
        assert_eq!(
            (a.first0, a.count0, a.first1, a.count1, a.count),
            (5, 100, 105, 50, 150)
        );
        assert_eq!((b.first0, b.count0, b.count1, b.count), (200, 100, 0, 100));
        // The grids follow the counters and each other, and fill the words.
        assert_eq!(a.first_tile, GPU_COUNTERS);
        assert_eq!(b.first_tile, a.first_tile + a.columns * a.rows);
        assert_eq!(p.words, b.first_tile + b.columns * b.rows);
        // The block sums: 100 and 50 instances are a block each, then 100.
        assert_eq!((a.first_block, b.first_block, p.blocks), (0, 2, 3));
        // Nothing to cull: no plan at all, and no tiles.
        let none = plan(passes.iter(), &[None, None, None, None], &slots, bounds);
        assert_eq!(none, GpuCullPlan::default());
    }
}
