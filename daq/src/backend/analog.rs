//! A source of hardware-timed analog scans: what the hardware backend reads and the
//! Comedi card (or a fake in tests) provides. Its own module, so the card's driver
//! and the backend that uses it both depend on it and not on each other.

/// What a read got from the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScanInfo {
    /// Complete scans still waiting in the card's buffer after this one.
    pub backlog: u32,
}

/// A source of hardware-timed scans in volts (the Comedi card; a fake in tests).
pub trait AnalogInput {
    /// Block until the next scan has arrived and write its voltages, one per mapped
    /// channel in map order. The first call starts the acquisition.
    fn read_volts(&mut self, volts: &mut [f64]) -> Result<ScanInfo, String>;
}

impl<A: AnalogInput + ?Sized> AnalogInput for Box<A> {
    fn read_volts(&mut self, volts: &mut [f64]) -> Result<ScanInfo, String> {
        (**self).read_volts(volts)
    }
}
