//! The protobuf codec of the generated service and client: prost's, with
//! one change. A request that is not valid protobuf is the client's
//! mistake, `INVALID_ARGUMENT` with what prost could not read; tonic's
//! prost codec answers `INTERNAL`, which docs/grpc.md keeps for our own
//! bugs.

use prost::Message;
use tonic::codec::{BufferSettings, Codec, DecodeBuf, Decoder};
use tonic::Status;
use tonic_prost::{ProstCodec, ProstDecoder, ProstEncoder};

/// [`ProstCodec`] whose decoder answers `INVALID_ARGUMENT` (see the module
/// documentation). Named in build.rs as the generated code's codec.
#[derive(Debug, Clone, Default)]
pub struct ProtobufCodec<T, U>(ProstCodec<T, U>);

impl<T, U> Codec for ProtobufCodec<T, U>
where
    T: Message + Send + 'static,
    U: Message + Default + Send + 'static,
{
    type Encode = T;
    type Decode = U;
    type Encoder = ProstEncoder<T>;
    type Decoder = ProtobufDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        self.0.encoder()
    }

    fn decoder(&mut self) -> Self::Decoder {
        ProtobufDecoder(self.0.decoder())
    }
}

/// [`ProstDecoder`] with its failures as `INVALID_ARGUMENT`.
#[derive(Debug, Clone, Default)]
pub struct ProtobufDecoder<U>(ProstDecoder<U>);

impl<U: Message + Default> Decoder for ProtobufDecoder<U> {
    type Item = U;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<U>, Status> {
        self.0
            .decode(buf)
            .map_err(|e| Status::invalid_argument(format!("the message is not valid protobuf: {}", e.message())))
    }

    fn buffer_settings(&self) -> BufferSettings {
        self.0.buffer_settings()
    }
}
