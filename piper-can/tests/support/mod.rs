//! The library's emulated firmware ([`piper_can::emulated::EmulatedArm`]) with a log of every
//! message it received, for tests that check what was sent and in which order.
#![allow(dead_code)]

use piper_can::codec::Message;
use piper_can::emulated::EmulatedArm;
use piper_can::frame::CanFrame;

pub struct FakeArm {
    pub arm: EmulatedArm,
    pub received: Vec<Message>,
}

impl FakeArm {
    pub fn new(q_millideg: [i32; 6]) -> Self {
        Self {
            arm: EmulatedArm::new(q_millideg),
            received: Vec::new(),
        }
    }

    pub fn on_frame(&mut self, f: &CanFrame) {
        if let Some(m) = self.arm.on_frame(f) {
            self.received.push(m);
        }
    }
}

impl std::ops::Deref for FakeArm {
    type Target = EmulatedArm;
    fn deref(&self) -> &EmulatedArm {
        &self.arm
    }
}

impl std::ops::DerefMut for FakeArm {
    fn deref_mut(&mut self) -> &mut EmulatedArm {
        &mut self.arm
    }
}
