//! The `imu` kind: one IMU sample, accelerometer and gyro in the IMU's frame
//! (`header.frame_id`), as ColoRadar's `imu_data.txt` rows and the
//! simulator's IMU give them.

use radarflow_core::message::{
    DType, Message, MessageError, MessageHeader, PortSchema, Shape, TensorSchema,
};
use radarflow_core::plugin::{Outputs, PluginError, PortId};

/// Kind name of IMU samples.
pub const IMU: &str = "imu";

/// One IMU sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Imu {
    /// Specific force, m/s^2 (x, y, z).
    pub accel: [f64; 3],
    /// Angular rate, rad/s (x, y, z).
    pub gyro: [f64; 3],
}

impl Imu {
    /// The schema: `accel` f64 [3], `gyro` f64 [3].
    pub fn schema() -> PortSchema {
        PortSchema::of_kind(
            IMU,
            vec![
                TensorSchema::new("accel", DType::F64, Shape::fixed(&[3])),
                TensorSchema::new("gyro", DType::F64, Shape::fixed(&[3])),
            ],
        )
    }

    /// Reads an IMU message.
    pub fn read(msg: &Message) -> Result<Imu, MessageError> {
        let three = |name: &str| -> Result<[f64; 3], MessageError> {
            let d = msg.tensor::<f64>(name)?.data();
            <[f64; 3]>::try_from(d).map_err(|_| {
                crate::inconsistent(IMU, format!("{name} has {} values, not 3", d.len()))
            })
        };
        Ok(Imu {
            accel: three("accel")?,
            gyro: three("gyro")?,
        })
    }

    /// An IMU message of this sample, for tests and tools.
    pub fn message(&self, header: MessageHeader) -> Message {
        crate::built(&Self::schema(), &[&[3], &[3]], header, |o| {
            o.tensor_mut::<f64>("accel")?
                .data_mut()
                .copy_from_slice(&self.accel);
            o.tensor_mut::<f64>("gyro")?
                .data_mut()
                .copy_from_slice(&self.gyro);
            Ok(())
        })
    }

    /// Lends a message on `port`, fills it with this sample and `header`, and
    /// sends it.
    pub fn send(
        &self,
        outputs: &mut Outputs<'_>,
        port: impl PortId + Copy,
        header: MessageHeader,
    ) -> Result<(), PluginError> {
        let mut msg = outputs.lend(port)?;
        *msg.header_mut() = header;
        msg.tensor_mut::<f64>("accel")?
            .data_mut()
            .copy_from_slice(&self.accel);
        msg.tensor_mut::<f64>("gyro")?
            .data_mut()
            .copy_from_slice(&self.gyro);
        outputs.send(port, msg)
    }
}
