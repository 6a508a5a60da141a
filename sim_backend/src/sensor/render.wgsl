// Flat-coloured or textured triangles with linear depth: the depth target receives the distance
// along the optical axis, exactly as the CPU ray caster measures it. Textures are looked up by
// hand from one storage buffer of texels (an atlas of every image, one after another), with the
// same wrap, filter and rounding arithmetic as `scene/texture.rs` and `shading.rs`.

struct View {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    // x, y: focal length over half the image width and height; z: near plane [m];
    // w: unused.
    projection: vec4<f32>,
    // x: depth_min [m], y: depth_max [m].
    depth_range: vec4<f32>,
}

// One image in the atlas: its first texel, its size, and its sampler: bits 0-1 wrap along u,
// bits 2-3 wrap along v (0 repeat, 1 clamp to edge, 2 mirrored repeat), bit 4 bilinear.
struct TextureInfo {
    offset: u32,
    width: u32,
    height: u32,
    mode: u32,
}

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var<storage, read> texels: array<u32>;
@group(0) @binding(2) var<storage, read> textures: array<TextureInfo>;

const NO_TEXTURE: u32 = 0xffffffffu;

struct Vertex {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    @location(1) depth: f32,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) tint: vec3<f32>,
    @location(4) @interpolate(flat) texture: u32,
}

@vertex
fn vs_main(
    @location(0) position: vec3<f32>,
    @location(1) colour: vec4<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) tint: vec3<f32>,
    @location(4) texture: u32,
) -> Vertex {
    let d = position - view.eye.xyz;
    let z = dot(d, view.forward.xyz);
    var out: Vertex;
    // Reversed, infinite-far depth: near / z, so nearer is greater and nothing is cut far away.
    out.clip = vec4<f32>(
        dot(d, view.right.xyz) * view.projection.x,
        dot(d, view.up.xyz) * view.projection.y,
        view.projection.z,
        z,
    );
    out.colour = colour;
    out.depth = z;
    out.uv = uv;
    out.tint = tint;
    out.texture = texture;
    return out;
}

// A coordinate brought into one period of its wrap mode (texture.rs's `reduce`).
fn reduce(mode: u32, u: f32) -> f32 {
    if mode == 1u {
        return clamp(u, -1.0, 2.0);
    }
    if mode == 2u {
        return u - 2.0 * floor(u * 0.5);
    }
    return u - floor(u);
}

fn period(i: i32, p: i32) -> i32 {
    if i < 0 {
        return i + p;
    }
    if i >= p {
        return i - p;
    }
    return i;
}

// A texel index at most one period outside 0..n folded into it (texture.rs's `wrap`).
fn wrap(mode: u32, i: i32, n: i32) -> i32 {
    if mode == 1u {
        return clamp(i, 0, n - 1);
    }
    if mode == 2u {
        let m = period(i, 2 * n);
        return select(m, 2 * n - 1 - m, m >= n);
    }
    return period(i, n);
}

fn texel(t: TextureInfo, x: i32, y: i32) -> vec3<f32> {
    let w = texels[t.offset + u32(y) * t.width + u32(x)];
    return vec3<f32>(f32(w & 0xffu), f32((w >> 8u) & 0xffu), f32((w >> 16u) & 0xffu));
}

fn lerp3(a: vec3<f32>, b: vec3<f32>, t: f32) -> vec3<f32> {
    return a + (b - a) * t;
}

fn sample(t: TextureInfo, uv: vec2<f32>) -> vec3<f32> {
    let w = i32(t.width);
    let h = i32(t.height);
    let wrap_u = t.mode & 3u;
    let wrap_v = (t.mode >> 2u) & 3u;
    let x = reduce(wrap_u, uv.x) * f32(w);
    let y = reduce(wrap_v, uv.y) * f32(h);
    if (t.mode & 16u) == 0u {
        return texel(t, wrap(wrap_u, i32(floor(x)), w), wrap(wrap_v, i32(floor(y)), h));
    }
    let xs = x - 0.5;
    let ys = y - 0.5;
    let x0 = floor(xs);
    let y0 = floor(ys);
    let ax = xs - x0;
    let ay = ys - y0;
    let xa = wrap(wrap_u, i32(x0), w);
    let xb = wrap(wrap_u, i32(x0) + 1, w);
    let ya = wrap(wrap_v, i32(y0), h);
    let yb = wrap(wrap_v, i32(y0) + 1, h);
    let top = lerp3(texel(t, xa, ya), texel(t, xb, ya), ax);
    let bottom = lerp3(texel(t, xa, yb), texel(t, xb, yb), ax);
    return lerp3(top, bottom, ay);
}

struct Targets {
    @location(0) colour: vec4<f32>,
    @location(1) depth: f32,
}

@fragment
fn fs_main(in: Vertex) -> Targets {
    var out: Targets;
    if in.texture == NO_TEXTURE {
        out.colour = in.colour;
    } else {
        let lit = clamp(sample(textures[in.texture], in.uv) * in.tint, vec3<f32>(0.0), vec3<f32>(255.0));
        out.colour = vec4<f32>(floor(lit + 0.5) / 255.0, 1.0);
    }
    out.depth = clamp(in.depth, view.depth_range.x, view.depth_range.y);
    return out;
}
