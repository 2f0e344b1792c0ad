//! A checked reader of the CDR payloads a bag of this kind carries, and the message types it
//! decodes.

/// A reader of one XCDR1 payload as ROS 2 writes it: a 4-byte encapsulation header (byte 1:
/// 0 or 2 big endian, 1 or 3 little endian), then primitives aligned to their size counted from
/// the byte after the header. Every length and count is checked against the bytes left before
/// anything is allocated: the `cdr` crate sizes a string's buffer from its length prefix first,
/// so one corrupt message could ask for 4 GiB (found by fuzzing `ros_message`).
pub(crate) struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
    little: bool,
}

pub(crate) type CdrResult<T> = std::result::Result<T, String>;

impl<'a> Cdr<'a> {
    fn new(buf: &'a [u8]) -> CdrResult<Cdr<'a>> {
        if buf.len() < 4 {
            return Err("shorter than the 4-byte encapsulation header".into());
        }
        let little = match buf[1] {
            0 | 2 => false,
            1 | 3 => true,
            k => return Err(format!("encapsulation kind {k} is not CDR")),
        };
        Ok(Cdr {
            buf,
            pos: 4,
            little,
        })
    }

    fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize) -> CdrResult<&'a [u8]> {
        if n > self.left() {
            return Err(format!(
                "truncated: {n} bytes wanted at byte {}, {} left",
                self.pos,
                self.left()
            ));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn align(&mut self, n: usize) -> CdrResult<()> {
        let pad = (n - (self.pos - 4) % n) % n;
        self.take(pad).map(|_| ())
    }

    fn fixed<const N: usize>(&mut self) -> CdrResult<[u8; N]> {
        self.align(N)?;
        let mut b: [u8; N] = self
            .take(N)?
            .try_into()
            .map_err(|_| "internal: slice size".to_string())?;
        if !self.little {
            b.reverse();
        }
        Ok(b)
    }

    fn u8(&mut self) -> CdrResult<u8> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> CdrResult<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>()?))
    }
    fn i32(&mut self) -> CdrResult<i32> {
        Ok(i32::from_le_bytes(self.fixed::<4>()?))
    }
    fn f32(&mut self) -> CdrResult<f32> {
        Ok(f32::from_le_bytes(self.fixed::<4>()?))
    }
    fn f64(&mut self) -> CdrResult<f64> {
        Ok(f64::from_le_bytes(self.fixed::<8>()?))
    }

    /// A sequence count whose elements take at least `min_size` bytes each.
    fn count(&mut self, min_size: usize) -> CdrResult<usize> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_size.max(1)) > self.left() {
            return Err(format!(
                "a count of {n} at byte {} cannot fit in the {} bytes left",
                self.pos,
                self.left()
            ));
        }
        Ok(n)
    }

    fn bytes(&mut self) -> CdrResult<&'a [u8]> {
        let n = self.count(1)?;
        self.take(n)
    }

    /// A string: length including the terminating NUL, then the bytes.
    fn string(&mut self) -> CdrResult<String> {
        let b = self.bytes()?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| "a string is not UTF-8".to_string())
    }

    fn time(&mut self) -> CdrResult<Time> {
        Ok(Time {
            sec: self.i32()?,
            nanosec: self.u32()?,
        })
    }

    fn header(&mut self) -> CdrResult<Header> {
        let stamp = self.time()?;
        self.string()?; // frame_id
        Ok(Header { stamp })
    }

    fn point(&mut self) -> CdrResult<Point> {
        Ok(Point {
            x: self.f64()?,
            y: self.f64()?,
            z: self.f64()?,
        })
    }

    /// geometry_msgs/Pose: the position (the orientation is read past).
    fn pose(&mut self) -> CdrResult<Point> {
        let p = self.point()?;
        for _ in 0..4 {
            self.f64()?;
        }
        Ok(p)
    }

    /// The end of a message: at most 3 bytes of padding may follow.
    fn finish(&self) -> CdrResult<()> {
        if self.left() > 3 {
            return Err(format!("{} bytes left after the message", self.left()));
        }
        Ok(())
    }
}

pub(crate) struct Time {
    pub(crate) sec: i32,
    pub(crate) nanosec: u32,
}

pub(crate) struct Header {
    pub(crate) stamp: Time,
}

pub(crate) struct Point {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

pub(crate) struct PoseArray {
    pub(crate) header: Header,
    pub(crate) poses: Vec<Point>,
}

pub(crate) fn pose_array(data: &[u8]) -> CdrResult<PoseArray> {
    let mut c = Cdr::new(data)?;
    let header = c.header()?;
    let n = c.count(56)?;
    let poses = (0..n).map(|_| c.pose()).collect::<CdrResult<_>>()?;
    c.finish()?;
    Ok(PoseArray { header, poses })
}

/// The parts of a visualization_msgs/Marker that carry a skeleton joint.
pub(crate) struct Marker {
    pub(crate) header: Header,
    pub(crate) ns: String,
    pub(crate) id: i32,
    pub(crate) action: i32,
    pub(crate) position: Point,
}

/// MarkerArray in the layout of Humble and later (`humble`), or of Foxy and Galactic (no
/// texture_resource, texture, uv_coordinates, mesh_file).
pub(crate) fn marker_array(data: &[u8], humble: bool) -> CdrResult<Vec<Marker>> {
    let mut c = Cdr::new(data)?;
    let n = c.count(64)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = c.header()?;
        let ns = c.string()?;
        let id = c.i32()?;
        c.i32()?; // type
        let action = c.i32()?;
        let position = c.pose()?;
        c.point()?; // scale
        for _ in 0..4 {
            c.f32()?; // color
        }
        c.time()?; // lifetime
        c.u8()?; // frame_locked
        let points = c.count(24)?;
        for _ in 0..points {
            c.point()?;
        }
        let colors = c.count(16)?;
        for _ in 0..4 * colors {
            c.f32()?;
        }
        if humble {
            c.string()?; // texture_resource
            c.header()?; // texture: sensor_msgs/CompressedImage
            c.string()?;
            c.bytes()?;
            let uv = c.count(8)?;
            for _ in 0..2 * uv {
                c.f32()?;
            }
        }
        c.string()?; // text
        c.string()?; // mesh_resource
        if humble {
            c.string()?; // mesh_file.filename
            c.bytes()?; // mesh_file.data
        }
        c.u8()?; // mesh_use_embedded_materials
        out.push(Marker {
            header,
            ns,
            id,
            action,
            position,
        });
    }
    c.finish()?;
    Ok(out)
}

pub(crate) struct CompressedImage<'a> {
    pub(crate) header: Header,
    pub(crate) format: String,
    pub(crate) data: &'a [u8],
}

pub(crate) fn compressed_image(data: &[u8]) -> CdrResult<CompressedImage<'_>> {
    let mut c = Cdr::new(data)?;
    let header = c.header()?;
    let format = c.string()?;
    let data = c.bytes()?;
    c.finish()?;
    Ok(CompressedImage {
        header,
        format,
        data,
    })
}

pub(crate) struct Image<'a> {
    pub(crate) header: Header,
    pub(crate) height: u32,
    pub(crate) width: u32,
    pub(crate) encoding: String,
    pub(crate) step: u32,
    pub(crate) data: &'a [u8],
}

pub(crate) fn image(data: &[u8]) -> CdrResult<Image<'_>> {
    let mut c = Cdr::new(data)?;
    let header = c.header()?;
    let height = c.u32()?;
    let width = c.u32()?;
    let encoding = c.string()?;
    c.u8()?; // is_bigendian: 8-bit encodings only, so it does not matter
    let step = c.u32()?;
    let data = c.bytes()?;
    c.finish()?;
    Ok(Image {
        header,
        height,
        width,
        encoding,
        step,
        data,
    })
}
