// The ripple's phase noise. CPU twin: engine::core::noise (same operations).
// NOISE_KIND 0: value noise on an integer lattice hashed with PCG
// (Jarzynski & Olano, JCGT 2020), exact on every GPU; 1: the original's
// frac(sin(dot(p, c)) * 43758.5453), kept for comparison. The kind is the
// caller's pipeline constant (lit.wgsl's NOISE_KIND).

#define_import_path engine::noise

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn lattice(x: i32, y: i32) -> f32 {
    let h = pcg(bitcast<u32>(x) + pcg(bitcast<u32>(y)));
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

fn value_noise(p: vec2<f32>) -> f32 {
    let cell = floor(p);
    let f = p - cell;
    let fade = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
    let x = i32(cell.x);
    let y = i32(cell.y);
    let a = lattice(x, y);
    let b = lattice(x + 1, y);
    let c = lattice(x, y + 1);
    let d = lattice(x + 1, y + 1);
    let ab = a + (b - a) * fade.x;
    let cd = c + (d - c) * fade.x;
    return ab + (cd - ab) * fade.y;
}

fn seed_hash(p: vec2<f32>) -> f32 {
    return fract(sin(dot(p, vec2<f32>(12.9898, 78.233))) * 43758.5453);
}

fn ripple_noise(p: vec2<f32>, kind: u32) -> f32 {
    if kind == 1u {
        return seed_hash(p);
    }
    return value_noise(p);
}
