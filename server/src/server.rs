//! Serving: `run(data_dir, listener, zenoh, shutdown)` in the style of mini-redis — the caller
//! binds gRPC (and says how to join Zenoh, if at all), `run` serves until `shutdown` resolves,
//! then parks every session, finishes their recordings, leaves Zenoh and closes the database
//! before returning.

use std::future::Future;
use std::path::Path;
use std::sync::Arc;

use motion_proto::v1::motion_cueing_server::MotionCueingServer;
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;

use crate::grpc::Service;
use crate::sessions::Registry;
use crate::storage::{StorageError, Store};
use crate::zenoh::ZenohTransport;

/// Why serving stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The database could not be opened.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// gRPC reflection could not be built from the descriptor sets.
    #[error("building gRPC reflection: {0}")]
    Reflection(String),
    /// The gRPC server failed.
    #[error("gRPC server: {0}")]
    Transport(String),
    /// Zenoh could not be joined.
    #[error(transparent)]
    Zenoh(#[from] crate::zenoh::ZenohError),
}

/// Serves gRPC on `listener` (and Zenoh with `zenoh`, unless `None`) with data in `data_dir`
/// until `shutdown` resolves.
pub async fn run(
    data_dir: &Path,
    listener: TcpListener,
    zenoh: Option<zenoh::Config>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(motion_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServeError::Reflection(e.to_string()))?;
    let store = Store::open(data_dir).await?;
    let recovered = match store.recover_aborted().await {
        Ok(ids) => ids,
        Err(e) => {
            store.close().await;
            return Err(e.into());
        }
    };
    for id in recovered {
        tracing::warn!(session = %id, "closed as aborted: it was left open when the server last stopped");
    }
    let registry = Arc::new(Registry::new(store.clone(), data_dir));
    let zenoh = match zenoh {
        Some(config) => match ZenohTransport::start(config, Arc::clone(&registry)).await {
            Ok(z) => Some(z),
            Err(e) => {
                store.close().await;
                return Err(e.into());
            }
        },
        None => None,
    };
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<MotionCueingServer<Service>>()
        .await;
    let address = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    tracing::info!(grpc = %address, data_dir = %data_dir.display(), "serving");
    let parking = Arc::clone(&registry);
    let after = Arc::clone(&registry);
    let result = tonic::transport::Server::builder()
        .add_service(health)
        .add_service(reflection)
        .add_service(MotionCueingServer::new(Service::new(registry)))
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), async move {
            shutdown.await;
            tracing::info!("shutting down: parking every session");
            health_reporter
                .set_not_serving::<MotionCueingServer<Service>>()
                .await;
            parking.park_all().await;
        })
        .await;
    // Again, in case serving failed before the shutdown: no session outlives the server, and
    // every one has ended before Zenoh goes and the database closes.
    after.park_all().await;
    if let Some(zenoh) = zenoh {
        zenoh.stop().await;
    }
    store.close().await;
    tracing::info!("stopped");
    result.map_err(|e| ServeError::Transport(e.to_string()))
}
