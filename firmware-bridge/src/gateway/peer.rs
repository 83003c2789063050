//! Who is on the other end of a loopback TCP connection: the uid that owns the client's socket,
//! from the kernel's socket tables (`/proc/net/tcp`, `/proc/net/tcp6`). On loopback both ends
//! are sockets of this machine, so the client's end is listed with its owner.

use std::net::{IpAddr, SocketAddr};

/// The kernel's notation of an address in `/proc/net/tcp*`: the address as 32-bit words in host
/// (little-endian) byte order, in hex, then `:` and the port in hex.
fn proc_net_addr(addr: SocketAddr) -> String {
    let port = addr.port();
    match addr.ip() {
        IpAddr::V4(v4) => format!("{:08X}:{port:04X}", u32::from_ne_bytes(v4.octets())),
        IpAddr::V6(v6) => {
            let o = v6.octets();
            let words: String = o
                .chunks_exact(4)
                .map(|w| format!("{:08X}", u32::from_ne_bytes([w[0], w[1], w[2], w[3]])))
                .collect();
            format!("{words}:{port:04X}")
        }
    }
}

/// In a `/proc/net/tcp*` table, the uid of the socket whose local address is `client` and whose
/// remote address is `server` (the client's end of a connection to the server).
pub fn find_uid(table: &str, client: SocketAddr, server: SocketAddr) -> Option<u32> {
    let (local, remote) = (proc_net_addr(client), proc_net_addr(server));
    table.lines().skip(1).find_map(|line| {
        let f: Vec<&str> = line.split_whitespace().collect();
        // sl local_address rem_address st tx:rx tr:when retrnsmt uid ...
        (f.len() > 7 && f[1].eq_ignore_ascii_case(&local) && f[2].eq_ignore_ascii_case(&remote))
            .then(|| f[7].parse().ok())
            .flatten()
    })
}

/// A client address as the kernel lists it: an IPv4-mapped IPv6 address (`::ffff:127.0.0.1`) is
/// an IPv4 socket's.
fn canonical(addr: SocketAddr) -> SocketAddr {
    match addr.ip() {
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => SocketAddr::new(IpAddr::V4(v4), addr.port()),
            None => addr,
        },
        IpAddr::V4(_) => addr,
    }
}

/// The uid owning the client's end (`client`) of a loopback connection to `server`; `None` when
/// the kernel does not list it (the client already closed, or it is not on this machine).
pub fn peer_uid(client: SocketAddr, server: SocketAddr) -> std::io::Result<Option<u32>> {
    let (client, server) = (canonical(client), canonical(server));
    let table = match client.ip() {
        IpAddr::V4(_) => "/proc/net/tcp",
        IpAddr::V6(_) => "/proc/net/tcp6",
    };
    let text = std::fs::read_to_string(table)?;
    Ok(find_uid(&text, client, server))
}

/// This process's uid (the one whose clients the gateway serves).
pub fn own_uid() -> u32 {
    crate::bus::ipc_root::current_uid()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::{Ipv4Addr, Ipv6Addr};

    const LOOPBACK_V4: Ipv4Addr = Ipv4Addr::LOCALHOST;
    const LOOPBACK_V6: Ipv6Addr = Ipv6Addr::LOCALHOST;

    /// Two ends of one connection, 127.0.0.1:45678 (uid 1001) to 127.0.0.1:29536 (uid 0), and the
    /// listener, as `/proc/net/tcp` shows them.
    const TCP: &str = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
   0: 0100007F:7360 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 1111 1 0000000000000000 100 0 0 10 0
   1: 0100007F:7360 0100007F:B26E 01 00000000:00000000 00:00000000 00000000     0        0 2222 1 0000000000000000 20 4 30 10 -1
   2: 0100007F:B26E 0100007F:7360 01 00000000:00000000 00:00000000 00000000  1001        0 3333 1 0000000000000000 20 4 30 10 -1
";

    #[test]
    fn the_clients_end_names_its_owner() {
        let server = SocketAddr::new(IpAddr::V4(LOOPBACK_V4), 0x7360);
        let client = SocketAddr::new(IpAddr::V4(LOOPBACK_V4), 0xB26E);
        assert_eq!(find_uid(TCP, client, server), Some(1001));
        // The server's own end is not the client's.
        assert_eq!(find_uid(TCP, server, client), Some(0));
        let gone = SocketAddr::new(IpAddr::V4(LOOPBACK_V4), 0xB26F);
        assert_eq!(find_uid(TCP, gone, server), None);
    }

    #[test]
    fn ipv6_loopback_is_written_as_the_kernel_does() {
        let a = SocketAddr::new(IpAddr::V6(LOOPBACK_V6), 0x7360);
        assert_eq!(proc_net_addr(a), "00000000000000000000000001000000:7360");
        let mapped: SocketAddr = "[::ffff:127.0.0.1]:80".parse().unwrap();
        assert_eq!(canonical(mapped), "127.0.0.1:80".parse().unwrap());
    }

    #[test]
    fn a_real_loopback_connection_is_ours() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let server = l.local_addr().unwrap();
        let c = std::net::TcpStream::connect(server).unwrap();
        let (_s, client) = l.accept().unwrap();
        assert_eq!(client, c.local_addr().unwrap());
        assert_eq!(peer_uid(client, server).unwrap(), Some(own_uid()));
    }
}
