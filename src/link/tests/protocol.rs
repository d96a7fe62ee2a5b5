//! The protocol surface PX4 clients expect beyond commands and streams: PROTOCOL_VERSION, home on
//! request, component metadata, PARAM_ERROR and read-only refusals, the delayed broadcast of
//! changed parameters, FTP and the log protocol, all through a real [`Link`].

use super::*;

fn request(id: f32) -> MavMessage {
    command_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            id,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
        ],
        (1, 1),
    )
}

/// A COMMAND_LONG of a deprecated command (the legacy request commands).
#[allow(deprecated)]
fn legacy(command: MavCmd, p1: f32) -> MavMessage {
    command_long(command, [p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (1, 1))
}

#[test]
#[allow(deprecated)]
fn protocol_version_is_answered_to_the_command_and_to_request_message() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    for r in [
        exchange(
            &mut link,
            &mut v,
            &legacy(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION, 1.0),
            MavlinkVersion::V2,
        ),
        exchange(&mut link, &mut v, &request(300.0), MavlinkVersion::V2),
    ] {
        assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED, "{r:?}");
        let pv = r.iter().find_map(|m| match m {
            MavMessage::PROTOCOL_VERSION(p) => Some(p.clone()),
            _ => None,
        });
        let pv = pv.unwrap_or_else(|| panic!("no PROTOCOL_VERSION in {r:?}"));
        assert_eq!(
            (pv.version, pv.min_version, pv.max_version),
            (200, 100, 200)
        );
    }
}

#[test]
#[allow(deprecated)]
fn get_home_position_acks_and_sends_home() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let r = exchange(
        &mut link,
        &mut v,
        &legacy(MavCmd::MAV_CMD_GET_HOME_POSITION, 0.0),
        MavlinkVersion::V2,
    );
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    let home = r.iter().find_map(|m| match m {
        MavMessage::HOME_POSITION(h) => Some(h.clone()),
        _ => None,
    });
    let home = home.unwrap_or_else(|| panic!("no HOME_POSITION in {r:?}"));
    assert_eq!(home.latitude, 473_977_420);
}

#[test]
fn component_metadata_points_at_the_general_file_this_vehicle_serves() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let r = exchange(&mut link, &mut v, &request(397.0), MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    let cm = r.iter().find_map(|m| match m {
        MavMessage::COMPONENT_METADATA(c) => Some(c.clone()),
        _ => None,
    });
    let cm = cm.unwrap_or_else(|| panic!("no COMPONENT_METADATA in {r:?}"));
    let uri = cm.uri.to_str().unwrap_or("").to_string();
    assert_eq!(uri, "mftp://etc/extras/component_general.json");
    assert_eq!(cm.file_crc, ftp::files::metadata().general_crc);
    // The same file over FTP: its CRC matches what the message says.
    let path = uri.trim_start_matches("mftp://");
    let r = ftp_exchange(
        &mut link,
        &mut v,
        0,
        ftp::op::CALC_FILE_CRC32,
        0,
        path.as_bytes(),
    );
    assert_eq!(
        u32::from_le_bytes([r.1[0], r.1[1], r.1[2], r.1[3]]),
        cm.file_crc
    );
}

fn ftp_exchange(
    link: &mut Link,
    v: &mut TestVehicle,
    seq: u16,
    opcode: u8,
    offset: u32,
    data: &[u8],
) -> (ftp::Header, Vec<u8>) {
    let mut payload = [0u8; ftp::PAYLOAD_LEN];
    ftp::Header {
        seq,
        session: 0,
        opcode,
        size: data.len() as u8,
        req_opcode: 0,
        burst_complete: 0,
        offset,
    }
    .write(&mut payload);
    payload[12..12 + data.len()].copy_from_slice(data);
    let m = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    });
    let r = exchange(link, v, &m, MavlinkVersion::V2);
    let f = r
        .iter()
        .find_map(|m| match m {
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => Some(f.clone()),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no FTP reply in {r:?}"));
    assert_eq!(
        (f.target_system, f.target_component),
        GCS,
        "addressed to the requester"
    );
    let h = ftp::Header::read(&f.payload);
    (h, f.payload[12..12 + usize::from(h.size)].to_vec())
}

#[test]
fn ftp_through_the_link_serves_param_pck_and_naks_the_rest() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let (h, d) = ftp_exchange(
        &mut link,
        &mut v,
        0,
        ftp::op::OPEN_FILE_RO,
        0,
        b"@PARAM/param.pck",
    );
    assert_eq!((h.opcode, h.seq), (ftp::op::ACK, 1));
    assert!(u32::from_le_bytes([d[0], d[1], d[2], d[3]]) > 100);
    let (h, d) = ftp_exchange(&mut link, &mut v, 2, ftp::op::READ_FILE, 0, &[]);
    assert_eq!(h.opcode, ftp::op::ACK);
    assert_eq!(&d[..2], &ftp::pck::MAGIC.to_le_bytes());
    let (h, d) = ftp_exchange(&mut link, &mut v, 4, 16, 0, b"/");
    assert_eq!(
        (h.opcode, d[0]),
        (ftp::op::NAK, ftp::Nak::UnknownCommand as u8)
    );
    // FTP addressed to another vehicle: no answer.
    let mut payload = [0u8; ftp::PAYLOAD_LEN];
    payload[3] = ftp::op::LIST_DIRECTORY;
    let m = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 7,
        target_component: 1,
        payload,
    });
    assert!(exchange(&mut link, &mut v, &m, MavlinkVersion::V2).is_empty());
}

fn param_errors(msgs: &[MavMessage]) -> Vec<PARAM_ERROR_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_ERROR(e) => Some(e.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn an_unknown_name_gets_param_error_and_a_read_only_one_says_read_only() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    let r = exchange(
        &mut link,
        &mut v,
        &param_set("NO_SUCH_PARAM", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32),
        MavlinkVersion::V2,
    );
    let e = param_errors(&r);
    assert_eq!(e.len(), 1, "{r:?}");
    assert_eq!(e[0].error, MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST);
    assert_eq!(e[0].param_id.to_str().unwrap_or(""), "NO_SUCH_PARAM");
    assert_eq!((e[0].target_system, e[0].target_component), GCS);
    assert!(param_values(&r).is_empty());
    // PARAM_REQUEST_READ by name and by index.
    for (name, index) in [("NO_SUCH_PARAM", -1i16), ("", 30_000)] {
        let m = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: CharArray::from(name),
        });
        let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
        let e = param_errors(&r);
        assert_eq!(e.len(), 1, "{name} {index}");
        assert_eq!(e[0].param_index, index);
    }
    // MAV_TYPE is read-only: refused as read-only (not "out of range [2, 2]"), value echoed.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set(
            "MAV_TYPE",
            f32::from_bits(3),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    assert_eq!(
        param_errors(&r)[0].error,
        MavParamError::MAV_PARAM_ERROR_READ_ONLY
    );
    let texts = statustexts(&r);
    assert!(
        texts.iter().any(|t| t.contains("MAV_TYPE is read-only")),
        "{texts:?}"
    );
    assert!(
        !texts.iter().any(|t| t.contains("out of range")),
        "{texts:?}"
    );
    assert_eq!(param_values(&r)[0].param_value.to_bits(), 2);
    // Out of range: VALUE_OUT_OF_RANGE, the old value echoed after it.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set(
            "CTL_TYPE",
            f32::from_bits(9),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    assert_eq!(
        param_errors(&r)[0].error,
        MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    );
    let order: Vec<bool> = r
        .iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_ERROR(_) => Some(true),
            MavMessage::PARAM_VALUE(_) => Some(false),
            _ => None,
        })
        .collect();
    assert_eq!(order, vec![true, false], "PARAM_ERROR first, then the echo");
}

#[test]
fn a_changed_parameter_goes_out_again_on_every_link_5_ms_later() {
    let mut v = TestVehicle::new();
    let mut gcs = Link::new(LinkKind::Gcs, 1);
    let mut api = Link::new(LinkKind::Api, 1);
    let changed = |link: &mut Link, v: &mut TestVehicle, t: u64| {
        let mut out = Outbox::new();
        link.poll(t, v, &mut out);
        param_values(&replies(&out))
            .into_iter()
            .map(|p| p.param_id.to_str().unwrap_or("").to_string())
            .collect::<Vec<_>>()
    };
    // Both links have looked once.
    assert!(changed(&mut gcs, &mut v, 0).is_empty());
    assert!(changed(&mut api, &mut v, 0).is_empty());
    let r = exchange(
        &mut api,
        &mut v,
        &param_set(
            "SYS_FAILURE_EN",
            f32::from_bits(0),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    assert_eq!(param_values(&r).len(), 1, "the echo at once");
    for link in [&mut gcs, &mut api] {
        assert!(changed(link, &mut v, 1_000).is_empty(), "not yet");
        assert!(
            changed(link, &mut v, 5_000).is_empty(),
            "5 ms after it was noticed"
        );
        assert_eq!(changed(link, &mut v, 6_000), vec!["SYS_FAILURE_EN"]);
        assert!(changed(link, &mut v, 20_000).is_empty(), "once");
    }
    // A set that changes nothing is not broadcast again.
    exchange(
        &mut api,
        &mut v,
        &param_set(
            "SYS_FAILURE_EN",
            f32::from_bits(0),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    assert!(changed(&mut api, &mut v, 30_000).is_empty());
    assert!(changed(&mut api, &mut v, 40_000).is_empty());
}

#[test]
fn the_log_protocol_answers_even_without_logs() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    let m = MavMessage::LOG_REQUEST_LIST(LOG_REQUEST_LIST_DATA {
        start: 0,
        end: 0xFFFF,
        target_system: 1,
        target_component: 1,
    });
    assert!(exchange(&mut link, &mut v, &m, MavlinkVersion::V2).is_empty());
    let mut out = Outbox::new();
    link.poll(0, &mut v, &mut out);
    let entries: Vec<LOG_ENTRY_DATA> = replies(&out)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::LOG_ENTRY(e) => Some(e),
            _ => None,
        })
        .collect();
    assert_eq!(entries.len(), 1);
    assert_eq!(entries[0].num_logs, 0);
}

#[test]
fn a_param_pck_upload_over_the_link_is_reported_and_broadcast_on_the_other_link() {
    let mut v = TestVehicle::new();
    let mut api = Link::new(LinkKind::Api, 1);
    let mut gcs = Link::new(LinkKind::Gcs, 1);
    let mut out = Outbox::new();
    gcs.poll(0, &mut v, &mut out);
    let name = b"MPC_XY_P";
    let mut file = ftp::pck::MAGIC.to_le_bytes().to_vec();
    file.extend_from_slice(&1u16.to_le_bytes());
    file.extend_from_slice(&((6 + 2 + name.len() + 4) as u16).to_le_bytes());
    file.extend_from_slice(&[4, ((name.len() - 1) as u8) << 4]);
    file.extend_from_slice(name);
    file.extend_from_slice(&1.5f32.to_le_bytes());
    let (h, _) = ftp_exchange(
        &mut api,
        &mut v,
        0,
        ftp::op::CREATE_FILE,
        0,
        b"@PARAM/param.pck",
    );
    assert_eq!(h.opcode, ftp::op::ACK);
    let (h, _) = ftp_exchange(&mut api, &mut v, 2, ftp::op::WRITE_FILE, 0, &file);
    assert_eq!(h.opcode, ftp::op::ACK);
    let mut payload = [0u8; ftp::PAYLOAD_LEN];
    ftp::Header {
        seq: 4,
        session: 0,
        opcode: ftp::op::TERMINATE_SESSION,
        size: 0,
        req_opcode: 0,
        burst_complete: 0,
        offset: 0,
    }
    .write(&mut payload);
    let m = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    });
    let r = exchange(&mut api, &mut v, &m, MavlinkVersion::V2);
    let texts = statustexts(&r);
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("param.pck upload: 1 parameters set, 0 skipped")),
        "{texts:?}"
    );
    assert_eq!(v.params.get(Param::MpcXyP), ParamValue::Real(1.5));
    let mut seen = Vec::new();
    for t in [1_000u64, 7_000] {
        let mut out = Outbox::new();
        gcs.poll(t, &mut v, &mut out);
        seen.extend(
            param_values(&replies(&out))
                .into_iter()
                .map(|p| p.param_id.to_str().unwrap_or("").to_string()),
        );
    }
    assert_eq!(seen, vec!["MPC_XY_P"]);
}
