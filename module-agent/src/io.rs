//! The agent's hardware seams: what a real ESC driver and IMU would implement, and the
//! simulation backends that talk to plant-sim over the transport.

use mrfa_shared::{
    channels::{Channel, Inbox},
    transport::{Notifier, Publisher, Subscriber, Transport, TransportError},
    wire::{agent_to_plant::MotorSetpoint, plant_to_agent::SensorFrame},
};

/// A module's motor (ESC).
pub trait Motor {
    /// Commands the motor.
    fn apply(&mut self, setpoint: &MotorSetpoint) -> Result<(), TransportError>;
}

/// A module's sensors (IMU, altimeter, ESC telemetry).
pub trait Sensors {
    /// The newest frame not yet returned, if any.
    fn latest(&mut self) -> Result<Option<SensorFrame>, TransportError>;
}

/// The simulated ESC: setpoints go to plant-sim.
pub struct SimMotor {
    publisher: Box<dyn Publisher<MotorSetpoint>>,
    wake_plant: Box<dyn Notifier>,
}

impl SimMotor {
    /// Opens the motor channel.
    pub fn open(t: &impl Transport) -> Result<Self, TransportError> {
        Ok(Self { publisher: t.publisher(Channel::Motor)?, wake_plant: t.notifier(Inbox::Plant)? })
    }
}

impl Motor for SimMotor {
    fn apply(&mut self, sp: &MotorSetpoint) -> Result<(), TransportError> {
        self.publisher.publish(sp)?;
        self.wake_plant.notify()
    }
}

/// The simulated IMU: plant-sim's sensor frames.
pub struct SimSensors {
    subscriber: Box<dyn Subscriber<SensorFrame>>,
}

impl SimSensors {
    /// Opens the sensor channel.
    pub fn open(t: &impl Transport) -> Result<Self, TransportError> {
        Ok(Self { subscriber: t.subscriber(Channel::Sensors)? })
    }
}

impl Sensors for SimSensors {
    fn latest(&mut self) -> Result<Option<SensorFrame>, TransportError> {
        let mut newest = None;
        while let Some(f) = self.subscriber.try_recv()? {
            newest = Some(f);
        }
        Ok(newest)
    }
}
