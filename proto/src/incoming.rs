//! The connections a server accepts.

use tokio::net::{TcpListener, TcpStream};
use tokio_stream::wrappers::TcpListenerStream;
use tokio_stream::{Stream, StreamExt};

/// The connections accepted on `listener`, with Nagle's algorithm off. tonic sets
/// `TCP_NODELAY` only on sockets it binds itself; without it, an answer written in several
/// pieces (a frame step's reached state, say) waits for the caller's delayed ACK, some 40 ms.
pub fn nodelay_incoming(
    listener: TcpListener,
) -> impl Stream<Item = std::io::Result<TcpStream>> + Send + 'static {
    TcpListenerStream::new(listener).map(|accepted| {
        accepted.inspect(|stream| {
            // A socket that refuses the option still serves, only slower.
            let _ = stream.set_nodelay(true);
        })
    })
}
