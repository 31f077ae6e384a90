//! Reading a frame back to the CPU, only when asked ([`CaptureRequest`]): the
//! copy is recorded before submit, and [`finish_capture`] is the one place a
//! frame waits for the GPU, because its caller wants the pixels now. A
//! capture of an unchanged frame hands back the pixels of the last drawn
//! frame when it was captured, and needs a frame drawn when it was not.

use bevy_ecs::prelude::*;

use super::context::GpuContext;
use super::data::{CommandPart, FrameEncoder, FrameNeed, FrameTarget, NeedReason, Work};
use super::readback::{MapFlag, MapState};
use super::schedule::RenderSet;
use crate::app::{App, Plugin, Render};
use crate::core::color::linear_to_srgb;

/// Adds captures: the request, the copy before submit, the readback after it.
pub struct CapturePlugin;

impl Plugin for CapturePlugin {
    fn build(&self, app: &mut App) {
        app.world.init_resource::<CaptureRequest>();
        app.world.init_resource::<CapturedFrame>();
        app.world.init_resource::<CaptureInFlight>();
        app.world.init_resource::<LastCapture>();
        app.add_systems(Render, need_capture.in_set(RenderSet::Need));
        app.add_systems(Render, encode_capture.in_set(RenderSet::Copy));
        app.add_systems(Render, finish_capture.in_set(RenderSet::Readback));
    }
}

/// Set to ask for the next rendered frame's pixels.
#[derive(Resource, Debug, Default)]
pub struct CaptureRequest(pub bool);

/// Pixels of a captured frame.
#[derive(Debug, Clone, PartialEq)]
pub enum CapturePixels {
    /// sRGB-encoded 8-bit RGBA (from an sRGB or UNORM target).
    Rgba8(image::RgbaImage),
    /// Linear RGBA as f32 (from a float target), row-major.
    LinearF32(Vec<[f32; 4]>),
}

/// A frame read back from the GPU.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixels.
    pub pixels: CapturePixels,
}

impl Capture {
    /// The frame as an 8-bit sRGB image (float frames are encoded to sRGB, clamped).
    pub fn to_rgba8(&self) -> image::RgbaImage {
        match &self.pixels {
            CapturePixels::Rgba8(img) => img.clone(),
            CapturePixels::LinearF32(px) => {
                let mut img = image::RgbaImage::new(self.width, self.height);
                for (dst, src) in img.pixels_mut().zip(px) {
                    let enc = |c: f32| (linear_to_srgb(c) * 255.0 + 0.5) as u8;
                    *dst = image::Rgba([
                        enc(src[0]),
                        enc(src[1]),
                        enc(src[2]),
                        (src[3].clamp(0.0, 1.0) * 255.0 + 0.5) as u8,
                    ]);
                }
                img
            }
        }
    }
}

/// The last captured frame.
#[derive(Resource, Debug, Default)]
pub struct CapturedFrame(pub Option<Capture>);

/// The pixels of the last drawn frame, if it was captured: returned again,
/// without rendering, for a capture of an unchanged frame.
#[derive(Resource, Debug, Default)]
pub struct LastCapture(pub Option<Capture>);

/// The readback buffer of a capture in flight.
#[derive(Resource, Default)]
pub struct CaptureInFlight {
    buffer: Option<(wgpu::Buffer, u32, u32, u32, wgpu::TextureFormat)>,
}

fn bytes_per_pixel(format: wgpu::TextureFormat) -> Option<u32> {
    use wgpu::TextureFormat as F;
    match format {
        F::Rgba8Unorm | F::Rgba8UnormSrgb | F::Bgra8Unorm | F::Bgra8UnormSrgb => Some(4),
        F::Rgba16Float => Some(8),
        F::Rgba32Float => Some(16),
        _ => None,
    }
}

/// Pixels asked for and none kept from the last drawn frame: draw it again.
pub fn need_capture(request: Res<CaptureRequest>, last: Res<LastCapture>, mut need: ResMut<FrameNeed>) {
    if request.0 && last.0.is_none() {
        need.draw(NeedReason::Capture);
    }
}

/// The capture's state across frames.
#[derive(bevy_ecs::system::SystemParam)]
pub struct Captures<'w> {
    request: ResMut<'w, CaptureRequest>,
    in_flight: ResMut<'w, CaptureInFlight>,
    last: ResMut<'w, LastCapture>,
    captured: ResMut<'w, CapturedFrame>,
}

/// Records a copy of the output texture into a readback buffer, if asked;
/// for an unchanged frame, hands back the last capture instead.
pub fn encode_capture(
    ctx: Res<GpuContext>,
    need: Res<FrameNeed>,
    target: Res<FrameTarget>,
    mut encoder: ResMut<FrameEncoder>,
    captures: Captures,
    mut work: MessageWriter<Work>,
) {
    let Captures {
        mut request,
        mut in_flight,
        mut last,
        mut captured,
    } = captures;
    if !need.drawing() {
        if request.0 && last.0.is_some() {
            request.0 = false;
            captured.0 = last.0.clone();
        }
        return;
    }
    // A new frame is drawn: an older capture no longer shows the target.
    last.0 = None;
    if !request.0 {
        return;
    }
    request.0 = false;
    let (Some(texture), Some(encoder)) = (target.texture.as_ref(), encoder.get(CommandPart::Rest)) else {
        log::error!("capture asked for, but this frame has no readable target");
        return;
    };
    let Some(bpp) = bytes_per_pixel(target.format) else {
        log::error!("capture of {:?} targets is not supported", target.format);
        return;
    };
    let (w, h) = (target.width, target.height);
    let padded = (w * bpp).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("capture readback"),
        size: u64::from(padded) * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    in_flight.buffer = Some((buffer, w, h, padded, target.format));
    work.write(Work {
        resources_created: 1,
        readbacks_recorded: 1,
        ..Work::default()
    });
}

fn f16_to_f32(bits: u16) -> f32 {
    let sign = if bits & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((bits >> 10) & 0x1f);
    let frac = f32::from(bits & 0x3ff);
    match exp {
        0 => sign * frac * 2f32.powi(-24),
        31 if frac == 0.0 => sign * f32::INFINITY,
        31 => f32::NAN,
        _ => sign * (1.0 + frac / 1024.0) * 2f32.powi(exp - 15),
    }
}

/// After submit: waits for the capture copy and stores the pixels in [`CapturedFrame`].
pub fn finish_capture(
    ctx: Res<GpuContext>,
    mut in_flight: ResMut<CaptureInFlight>,
    mut captured: ResMut<CapturedFrame>,
    mut last: ResMut<LastCapture>,
    mut work: MessageWriter<Work>,
) {
    let Some((buffer, w, h, padded, format)) = in_flight.buffer.take() else {
        return;
    };

    let flag = MapFlag::default();
    flag.start(&buffer);
    let waited = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    work.write(Work {
        gpu_waits: 1,
        ..Work::default()
    });
    if let Err(e) = waited {
        log::error!("waiting for the capture failed: {e}");
        return;
    }
    if flag.state() != MapState::Mapped {
        log::error!("mapping the capture buffer failed");
        return;
    }
    let Ok(view) = buffer.get_mapped_range(..) else {
        log::error!("capture buffer could not be read");
        return;
    };
    let bpp = bytes_per_pixel(format).unwrap_or(4) as usize;
    let row = w as usize * bpp;
    let rows = view.chunks(padded as usize).take(h as usize).map(|r| &r[..row]);
    use wgpu::TextureFormat as F;
    let pixels = match format {
        F::Rgba16Float => CapturePixels::LinearF32(
            rows.flat_map(|r| {
                r.chunks(8).map(|p| {
                    let c = |i: usize| f16_to_f32(u16::from_le_bytes([p[2 * i], p[2 * i + 1]]));
                    [c(0), c(1), c(2), c(3)]
                })
            })
            .collect(),
        ),
        F::Rgba32Float => CapturePixels::LinearF32(
            rows.flat_map(|r| r.chunks(16).map(bytemuck::pod_read_unaligned::<[f32; 4]>))
                .collect(),
        ),
        _ => {
            let bgra = matches!(format, F::Bgra8Unorm | F::Bgra8UnormSrgb);
            let mut bytes = Vec::with_capacity(w as usize * h as usize * 4);
            for r in rows {
                for p in r.chunks(4) {
                    if bgra {
                        bytes.extend_from_slice(&[p[2], p[1], p[0], p[3]]);
                    } else {
                        bytes.extend_from_slice(p);
                    }
                }
            }
            match image::RgbaImage::from_raw(w, h, bytes) {
                Some(img) => CapturePixels::Rgba8(img),
                None => {
                    log::error!("capture had the wrong size");
                    return;
                }
            }
        }
    };
    drop(view);
    buffer.unmap();
    work.write(Work {
        readbacks: 1,
        ..Work::default()
    });
    let capture = Capture {
        width: w,
        height: h,
        pixels,
    };
    last.0 = Some(capture.clone());
    captured.0 = Some(capture);
}
