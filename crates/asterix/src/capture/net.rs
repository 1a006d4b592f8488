//! Link, IP and UDP headers of a captured frame -> the UDP payload. Also
//! builds Ethernet/IPv4/UDP frames for the capture writers.

use super::CaptureError;

/// Link-layer header types (tcpdump LINKTYPE_*) this reader unwraps.
pub mod linktype {
    pub const NULL: u32 = 0;
    pub const ETHERNET: u32 = 1;
    pub const RAW: u32 = 101;
    pub const LOOP: u32 = 108;
    pub const LINUX_SLL: u32 = 113;
    pub const IPV4: u32 = 228;
    pub const IPV6: u32 = 229;
    pub const LINUX_SLL2: u32 = 276;
}

/// What a frame turned out to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Packet<'a> {
    /// A UDP datagram's payload with its ports.
    Udp {
        src_port: u16,
        dst_port: u16,
        payload: &'a [u8],
    },
    /// Not UDP over IP (ARP, TCP, ...): skipped, counted.
    Other,
}

fn short(what: &'static str) -> CaptureError {
    CaptureError::BadFrame(what)
}

/// Unwraps a frame of link type `link` down to its UDP payload.
pub fn udp_payload(link: u32, frame: &[u8]) -> Result<Packet<'_>, CaptureError> {
    match link {
        linktype::ETHERNET => {
            if frame.len() < 14 {
                return Err(short("Ethernet header cut short"));
            }
            let mut et = u16::from_be_bytes([frame[12], frame[13]]);
            let mut pos = 14;
            // 802.1Q / 802.1ad tags, possibly stacked.
            while et == 0x8100 || et == 0x88A8 {
                if frame.len() < pos + 4 {
                    return Err(short("VLAN tag cut short"));
                }
                et = u16::from_be_bytes([frame[pos + 2], frame[pos + 3]]);
                pos += 4;
            }
            by_ethertype(et, &frame[pos..])
        }
        linktype::RAW | linktype::IPV4 | linktype::IPV6 => match frame.first().map(|b| b >> 4) {
            Some(4) => ipv4(frame),
            Some(6) => ipv6(frame),
            Some(_) => Ok(Packet::Other),
            None => Err(short("empty raw IP frame")),
        },
        linktype::NULL | linktype::LOOP => {
            if frame.len() < 4 {
                return Err(short("loopback header cut short"));
            }
            // The family is in host order of the capturing machine (NULL)
            // or big-endian (LOOP): look at the IP version instead.
            match frame.get(4).map(|b| b >> 4) {
                Some(4) => ipv4(&frame[4..]),
                Some(6) => ipv6(&frame[4..]),
                _ => Ok(Packet::Other),
            }
        }
        linktype::LINUX_SLL => {
            if frame.len() < 16 {
                return Err(short("Linux cooked header cut short"));
            }
            by_ethertype(u16::from_be_bytes([frame[14], frame[15]]), &frame[16..])
        }
        linktype::LINUX_SLL2 => {
            if frame.len() < 20 {
                return Err(short("Linux cooked v2 header cut short"));
            }
            by_ethertype(u16::from_be_bytes([frame[0], frame[1]]), &frame[20..])
        }
        other => Err(CaptureError::UnsupportedLinkType(other)),
    }
}

fn by_ethertype(et: u16, d: &[u8]) -> Result<Packet<'_>, CaptureError> {
    match et {
        0x0800 => ipv4(d),
        0x86DD => ipv6(d),
        _ => Ok(Packet::Other),
    }
}

fn ipv4(d: &[u8]) -> Result<Packet<'_>, CaptureError> {
    if d.len() < 20 {
        return Err(short("IPv4 header cut short"));
    }
    if d[0] >> 4 != 4 {
        return Err(short("IPv4 version field is not 4"));
    }
    let ihl = (d[0] & 0x0F) as usize * 4;
    let total = u16::from_be_bytes([d[2], d[3]]) as usize;
    if ihl < 20 || total < ihl {
        return Err(short("IPv4 header length fields inconsistent"));
    }
    if d.len() < total {
        return Err(CaptureError::SnapTruncated);
    }
    if d[9] != 17 {
        return Ok(Packet::Other);
    }
    let flags_frag = u16::from_be_bytes([d[6], d[7]]);
    if flags_frag & 0x3FFF != 0 {
        return Err(CaptureError::Fragmented);
    }
    udp(&d[ihl..total])
}

fn ipv6(d: &[u8]) -> Result<Packet<'_>, CaptureError> {
    if d.len() < 40 {
        return Err(short("IPv6 header cut short"));
    }
    let plen = u16::from_be_bytes([d[4], d[5]]) as usize;
    if d.len() < 40 + plen {
        return Err(CaptureError::SnapTruncated);
    }
    // Extension headers are not followed: ASTERIX feeds do not use them.
    match d[6] {
        17 => udp(&d[40..40 + plen]),
        44 => Err(CaptureError::Fragmented),
        _ => Ok(Packet::Other),
    }
}

fn udp(d: &[u8]) -> Result<Packet<'_>, CaptureError> {
    if d.len() < 8 {
        return Err(short("UDP header cut short"));
    }
    let len = u16::from_be_bytes([d[4], d[5]]) as usize;
    if len < 8 || len > d.len() {
        return Err(short("UDP length field inconsistent with the IP packet"));
    }
    Ok(Packet::Udp {
        src_port: u16::from_be_bytes([d[0], d[1]]),
        dst_port: u16::from_be_bytes([d[2], d[3]]),
        payload: &d[8..len],
    })
}

/// An Ethernet/IPv4/UDP frame carrying `payload` (checksums: IPv4 header
/// computed, UDP left 0 = none, as RFC 768 allows).
pub fn ethernet_udp_frame(payload: &[u8], src_port: u16, dst_port: u16) -> Vec<u8> {
    let mut f = Vec::with_capacity(42 + payload.len());
    f.extend_from_slice(&[0x01, 0x00, 0x5E, 0x00, 0x00, 0x01]); // dst MAC (multicast)
    f.extend_from_slice(&[0x02, 0x00, 0x00, 0x00, 0x00, 0x01]); // src MAC (local)
    f.extend_from_slice(&0x0800u16.to_be_bytes());
    let total = (20 + 8 + payload.len()) as u16;
    let mut ip = [0u8; 20];
    ip[0] = 0x45;
    ip[2..4].copy_from_slice(&total.to_be_bytes());
    ip[6] = 0x40; // don't fragment
    ip[8] = 16; // TTL
    ip[9] = 17;
    ip[12..16].copy_from_slice(&[192, 0, 2, 1]); // TEST-NET-1 source
    ip[16..20].copy_from_slice(&[239, 0, 0, 1]); // multicast group
    let mut sum = 0u32;
    for c in ip.chunks(2) {
        sum += u16::from_be_bytes([c[0], c[1]]) as u32;
    }
    while sum > 0xFFFF {
        sum = (sum & 0xFFFF) + (sum >> 16);
    }
    ip[10..12].copy_from_slice(&(!(sum as u16)).to_be_bytes());
    f.extend_from_slice(&ip);
    f.extend_from_slice(&src_port.to_be_bytes());
    f.extend_from_slice(&dst_port.to_be_bytes());
    f.extend_from_slice(&((8 + payload.len()) as u16).to_be_bytes());
    f.extend_from_slice(&[0, 0]);
    f.extend_from_slice(payload);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ethernet_round_trip() {
        let f = ethernet_udp_frame(b"hello", 4000, 8600);
        assert_eq!(
            udp_payload(linktype::ETHERNET, &f).unwrap(),
            Packet::Udp {
                src_port: 4000,
                dst_port: 8600,
                payload: b"hello"
            }
        );
        // Raw IP and Linux cooked framings of the same packet.
        assert!(matches!(
            udp_payload(linktype::RAW, &f[14..]).unwrap(),
            Packet::Udp {
                payload: b"hello",
                ..
            }
        ));
        let mut sll = vec![0u8; 14];
        sll.extend_from_slice(&f[12..]);
        assert!(matches!(
            udp_payload(linktype::LINUX_SLL, &sll).unwrap(),
            Packet::Udp { .. }
        ));
        // A VLAN tag.
        let mut v = f[..12].to_vec();
        v.extend_from_slice(&[0x81, 0x00, 0x00, 0x05]);
        v.extend_from_slice(&f[12..]);
        assert!(matches!(
            udp_payload(linktype::ETHERNET, &v).unwrap(),
            Packet::Udp {
                payload: b"hello",
                ..
            }
        ));
        // A valid IPv4 header checksum sums to 0xFFFF.
        let mut sum = 0u32;
        for c in f[14..34].chunks(2) {
            sum += u16::from_be_bytes([c[0], c[1]]) as u32;
        }
        while sum > 0xFFFF {
            sum = (sum & 0xFFFF) + (sum >> 16);
        }
        assert_eq!(sum, 0xFFFF);
    }

    #[test]
    fn faults() {
        let f = ethernet_udp_frame(b"hello", 1, 2);
        for cut in 0..f.len() {
            assert!(
                udp_payload(linktype::ETHERNET, &f[..cut]).is_err(),
                "cut {cut}"
            );
        }
        let mut frag = f.clone();
        frag[20] = 0x20; // more fragments
        assert_eq!(
            udp_payload(linktype::ETHERNET, &frag),
            Err(CaptureError::Fragmented)
        );
        let mut tcp = f.clone();
        tcp[23] = 6;
        assert_eq!(udp_payload(linktype::ETHERNET, &tcp), Ok(Packet::Other));
        assert_eq!(
            udp_payload(147, &f),
            Err(CaptureError::UnsupportedLinkType(147))
        );
    }
}
