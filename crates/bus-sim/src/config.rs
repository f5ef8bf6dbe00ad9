//! Bus and node configuration. Every field states its default.

pub use mdlg_wire::timing::Phy;

/// Bus-wide settings.
#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// Bit rates and format. Default: CAN FD 1 / 5 Mbit/s.
    pub phy: Phy,
    /// Seed of every random fault draw. Default: 1.
    pub seed: u64,
    /// Width of one bus-load bucket \[ns\]. Default: 1 ms.
    pub load_bucket_ns: u64,
    /// Keep a record of every frame on the bus (for candump / MCAP output).
    /// Default: false.
    pub record: bool,
    /// Nodes in bus-off rejoin by themselves after 128 × 11 recessive bits
    /// (ISO 11898-1 recovery); if false they stay off until
    /// [`crate::Bus::recover`]. Default: true.
    pub auto_recover: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            phy: Phy::default(),
            seed: 1,
            load_bucket_ns: 1_000_000,
            record: false,
            auto_recover: true,
        }
    }
}

/// Extra receive delay drawn per frame (an interrupt held off, a busy CPU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spike {
    /// Probability per delivered frame, 0 ..= 1.
    pub probability: f64,
    /// Added delay \[ns\].
    pub extra_ns: u64,
}

/// A node that floods the bus with a high-priority frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Babble {
    /// Identifier it sends (low = high priority).
    pub id: u16,
    /// Payload length \[bytes\] (a valid length for the layer).
    pub len: usize,
    /// Start \[ns\].
    pub from_ns: u64,
    /// End \[ns\].
    pub until_ns: u64,
}

/// Per-node faults, all seeded from [`BusConfig::seed`]. Default: none.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeFaults {
    /// Probability that this node's software drops a correctly received
    /// frame (receive overrun); the bus and the other nodes see nothing.
    pub rx_loss: f64,
    /// Bit error rate seen by this node's transceiver, per bit on the bus.
    /// A detected error makes it send an error flag (if error-active), which
    /// destroys the frame for everyone and makes the sender retransmit.
    pub bit_error_rate: f64,
    /// Receive-side latency spikes.
    pub spike: Option<Spike>,
    /// Flooding with a high-priority identifier.
    pub babble: Option<Babble>,
    /// Windows `[from, until)` \[ns\] in which the node is disconnected: it
    /// neither sends, receives nor acknowledges; its queue waits.
    pub offline: Vec<(u64, u64)>,
    /// Instants \[ns\] at which the controller is forced into bus-off (as if
    /// its transmit error counter had passed 255).
    pub bus_off_at: Vec<u64>,
}

/// One node on the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeConfig {
    /// Name, for logs and reports.
    pub name: String,
    /// Transmit queue depth \[frames\]; a full queue refuses. Default: 32.
    pub tx_depth: usize,
    /// Receive queue depth \[frames\]; a frame arriving at a full queue is
    /// lost and counted. Default: 64.
    pub rx_depth: usize,
    /// Controller + transceiver delay from `send` to the earliest start of
    /// arbitration \[ns\]. Default: 2 µs.
    pub tx_delay_ns: u64,
    /// Receive processing delay from the end of the frame to delivery
    /// \[ns\]. Default: 5 µs.
    pub rx_delay_ns: u64,
    /// Acceptance filters `(id, mask)`: a frame is accepted if any filter
    /// has `frame.id & mask == id & mask`. Empty: accept everything.
    /// Default: empty.
    pub filters: Vec<(u16, u16)>,
    /// Faults. Default: none.
    pub faults: NodeFaults,
}

impl NodeConfig {
    /// A node with default settings.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            tx_depth: 32,
            rx_depth: 64,
            tx_delay_ns: 2_000,
            rx_delay_ns: 5_000,
            filters: Vec::new(),
            faults: NodeFaults::default(),
        }
    }

    pub(crate) fn accepts(&self, id: u16) -> bool {
        self.filters.is_empty() || self.filters.iter().any(|&(f, m)| id & m == f & m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mdlg_wire::timing::exact_bits;
    use mdlg_wire::FdFrame;

    #[test]
    fn frame_time_uses_both_rates() {
        // 0x55 payload: no stuff bits in the data field.
        let f = FdFrame::new(0x555, &[0x55; 8]).unwrap();
        let b = exact_bits(&f);
        let t = Phy::FD_1_5.frame_ns(&f).unwrap();
        assert_eq!(t, u64::from(b.nominal) * 1000 + u64::from(b.data) * 200);
        assert_eq!(
            Phy::CLASSIC_1M.frame_ns(&FdFrame::new(1, &[0; 12]).unwrap()),
            None
        );
    }
}
