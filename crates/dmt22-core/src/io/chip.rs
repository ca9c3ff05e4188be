//! The sensors (chips) that event files name: their size, jAER class name and how they pack
//! x, y and polarity into a 32-bit address. Every reader and writer uses [`Chip`]; [`CHIPS`]
//! is the one table of known chips (the bindings export it as `dmt22._core.CHIPS`).

/// A known chip: its short name, jAER class, address layout and size (pixels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KnownChip {
    /// The short name users write (`DAVIS240C`).
    pub name: &'static str,
    /// jAER's chip class, written into AEDAT 2.0 headers.
    pub class: &'static str,
    pub layout: Layout,
    pub width: u16,
    pub height: u16,
    /// Upper-case pieces of a name (after its last `.`) that name this chip.
    matches: &'static [&'static str],
}

/// The known chips, the camera of DMT22 and EDAT24 (DAVIS240C) first.
pub const CHIPS: [KnownChip; 3] = [
    KnownChip {
        name: "DAVIS240C",
        class: "eu.seebetter.ini.chips.davis.DAVIS240C",
        layout: Layout::Davis,
        width: 240,
        height: 180,
        matches: &["DAVIS240"],
    },
    KnownChip {
        name: "DAVIS346",
        class: "eu.seebetter.ini.chips.davis.DAVIS346B",
        layout: Layout::Davis,
        width: 346,
        height: 260,
        matches: &["DAVIS346"],
    },
    KnownChip {
        name: "DVS128",
        class: "ch.unizh.ini.jaer.chip.retina.DVS128",
        layout: Layout::Dvs128,
        width: 128,
        height: 128,
        matches: &["DVS128", "TMPDIFF128"],
    },
];

/// How a chip packs x, y and polarity into an address.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// DAVIS240C and DAVIS346: x = bits 12-21, y = bits 22-30, polarity = bit 11 (1 = ON);
    /// bit 31 set = APS/IMU sample, bit 10 set = external input event.
    Davis,
    /// DVS128: x = bits 1-7, y = bits 8-14, bit 0 = 0 for ON (jAER flips the type bit).
    Dvs128,
}

/// A sensor jAER names in the `#AEChip:` header line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chip {
    /// jAER's chip class, written back into the header.
    pub class: String,
    pub layout: Layout,
    pub width: u16,
    pub height: u16,
}

/// What one address holds.
pub(crate) enum Address {
    Polarity {
        x: u16,
        y: u16,
        on: bool,
    },
    /// Not a polarity event (APS, IMU, external input): skipped.
    Other,
}

/// The names of the known chips, for messages: `DAVIS240C, DAVIS346, DVS128`.
pub fn known_names() -> String {
    CHIPS.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
}

impl Chip {
    /// The chip of a jAER class name or a short name (`DAVIS240C`, `DAVIS346`, `DVS128`),
    /// case-insensitive; `None` when unknown.
    pub fn from_name(name: &str) -> Option<Chip> {
        let short = name.rsplit('.').next().unwrap_or(name).to_ascii_uppercase();
        let known = CHIPS.iter().find(|k| k.matches.iter().any(|m| short.contains(m)))?;
        // Keep the file's own class name when it names a known chip.
        let class = if name.contains('.') { name.to_string() } else { known.class.to_string() };
        Some(Chip { class, layout: known.layout, width: known.width, height: known.height })
    }

    /// A chip of a bare sensor size (EVT files, live sources): DAVIS layout, no class name.
    pub fn of_size(width: u16, height: u16) -> Chip {
        Chip { class: String::new(), layout: Layout::Davis, width, height }
    }

    /// The DAVIS240C, the camera of DMT22 and EDAT24.
    pub fn davis240c() -> Chip {
        Chip::from_name("DAVIS240C").expect("a known chip")
    }

    #[inline(always)]
    pub(crate) fn decode(&self, a: u32) -> Address {
        match self.layout {
            Layout::Davis => {
                if a & (1 << 31) != 0 || a & (1 << 10) != 0 {
                    return Address::Other;
                }
                let x = ((a >> 12) & 0x3FF) as u16;
                let y = ((a >> 22) & 0x1FF) as u16;
                Address::Polarity { x, y, on: (a >> 11) & 1 == 1 }
            }
            Layout::Dvs128 => {
                if a & 0xFFFF_8000 != 0 {
                    return Address::Other;
                }
                Address::Polarity { x: ((a >> 1) & 0x7F) as u16, y: ((a >> 8) & 0x7F) as u16, on: a & 1 == 0 }
            }
        }
    }

    pub(crate) fn encode(&self, x: u16, y: u16, on: bool) -> u32 {
        match self.layout {
            Layout::Davis => (u32::from(y) << 22) | (u32::from(x) << 12) | (u32::from(on) << 11),
            Layout::Dvs128 => (u32::from(y) << 8) | (u32::from(x) << 1) | u32::from(!on),
        }
    }
}
