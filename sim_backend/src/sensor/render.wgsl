// Flat-coloured triangles with linear depth: the depth target receives the distance along the
// optical axis, exactly as the CPU ray caster measures it.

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

@group(0) @binding(0) var<uniform> view: View;

struct Vertex {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    @location(1) depth: f32,
}

@vertex
fn vs_main(@location(0) position: vec3<f32>, @location(1) colour: vec4<f32>) -> Vertex {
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
    return out;
}

struct Targets {
    @location(0) colour: vec4<f32>,
    @location(1) depth: f32,
}

@fragment
fn fs_main(in: Vertex) -> Targets {
    var out: Targets;
    out.colour = in.colour;
    out.depth = clamp(in.depth, view.depth_range.x, view.depth_range.y);
    return out;
}
