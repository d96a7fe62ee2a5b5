use super::*;
use crate::autopilot::ParamValue;

struct Fake {
    table: ParamTable,
    sets: usize,
}

impl FtpVehicle for Fake {
    fn params(&self) -> &ParamTable {
        &self.table
    }
    fn set_param(&mut self, p: Param, value: f64) -> bool {
        self.sets += 1;
        self.table.set(p, value).is_ok()
    }
}

fn fake() -> Fake {
    Fake {
        table: ParamTable::new(),
        sets: 0,
    }
}

const GCS: (u8, u8) = (255, 190);

fn req(seq: u16, opcode: u8, session: u8, offset: u32, data: &[u8]) -> [u8; PAYLOAD_LEN] {
    let mut p = [0u8; PAYLOAD_LEN];
    Header {
        seq,
        session,
        opcode,
        size: data.len() as u8,
        req_opcode: 0,
        burst_complete: 0,
        offset,
    }
    .write(&mut p);
    p[HEADER_LEN..HEADER_LEN + data.len()].copy_from_slice(data);
    p
}

fn ask(s: &mut FtpServer, v: &mut Fake, p: [u8; PAYLOAD_LEN]) -> (Header, Vec<u8>) {
    ask_from(s, v, p, GCS, 0)
}

fn ask_from(
    s: &mut FtpServer,
    v: &mut Fake,
    p: [u8; PAYLOAD_LEN],
    from: (u8, u8),
    now_us: u64,
) -> (Header, Vec<u8>) {
    let mut out = Vec::new();
    s.handle(&p, from, now_us, v, &mut out);
    assert_eq!(out.len(), 1, "one reply");
    assert_eq!(out[0].to, from);
    let h = Header::read(&out[0].payload);
    let data = out[0].payload[HEADER_LEN..HEADER_LEN + usize::from(h.size)].to_vec();
    (h, data)
}

fn nak_code(h: &Header, data: &[u8]) -> Option<u8> {
    (h.opcode == op::NAK).then(|| data[0])
}

#[test]
fn read_param_pck_in_chunks_matches_the_encoder_and_replies_follow_the_sequence() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let (h, d) = ask(
        &mut s,
        &mut v,
        req(10, op::OPEN_FILE_RO, 0, 0, b"@PARAM/param.pck\0"),
    );
    assert_eq!(
        (h.opcode, h.req_opcode, h.seq, h.size),
        (op::ACK, op::OPEN_FILE_RO, 11, 4)
    );
    let size = u32::from_le_bytes([d[0], d[1], d[2], d[3]]) as usize;
    let mut file = Vec::new();
    let mut seq = 12;
    while file.len() < size {
        let want = (size - file.len()).min(MAX_DATA) as u8;
        let mut p = req(seq, op::READ_FILE, h.session, file.len() as u32, &[]);
        p[4] = want;
        let (r, d) = ask(&mut s, &mut v, p);
        assert_eq!(
            (r.opcode, r.seq, r.offset as usize),
            (op::ACK, seq + 1, file.len())
        );
        file.extend_from_slice(&d);
        seq += 2;
    }
    assert_eq!(file.len(), size);
    let expect = pck::encode(
        &v.table,
        pck::Query::parse("", v.table.len()).unwrap_or_else(|_| panic!()),
        MAX_DATA,
    );
    assert_eq!(file, expect);
    // Past the end: EOF.
    let (r, d) = ask(
        &mut s,
        &mut v,
        req(seq, op::READ_FILE, h.session, size as u32, &[]),
    );
    assert_eq!(nak_code(&r, &d), Some(Nak::Eof as u8));
    assert_eq!(r.req_opcode, op::READ_FILE);
    let (r, _) = ask(
        &mut s,
        &mut v,
        req(seq + 2, op::TERMINATE_SESSION, h.session, 0, &[]),
    );
    assert_eq!(r.opcode, op::ACK);
    assert_eq!(s.open_sessions(), 0);
}

#[test]
fn a_burst_is_paced_per_poll_in_increasing_offsets_and_ends_with_eof() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let (h, d) = ask(
        &mut s,
        &mut v,
        req(
            0,
            op::OPEN_FILE_RO,
            0,
            0,
            b"@PARAM/param.pck?withdefaults=1",
        ),
    );
    let size = u32::from_le_bytes([d[0], d[1], d[2], d[3]]) as usize;
    assert!(size > 2 * MAX_DATA, "{size}");
    let mut out = Vec::new();
    s.handle(
        &req(100, op::BURST_READ_FILE, h.session, 0, &[]),
        GCS,
        0,
        &mut v,
        &mut out,
    );
    assert!(out.is_empty(), "no ACK for the burst request itself");
    let mut file = Vec::new();
    let mut seq = 101u16;
    let mut done = false;
    for tick in 0..100u64 {
        out.clear();
        s.poll(tick * 1000, &mut out);
        assert!(out.len() <= BURST_PACKETS_PER_POLL);
        for r in &out {
            let rh = Header::read(&r.payload);
            assert_eq!(rh.seq, seq);
            seq += 1;
            assert_eq!(rh.req_opcode, op::BURST_READ_FILE);
            if rh.opcode == op::NAK {
                assert_eq!(r.payload[HEADER_LEN], Nak::Eof as u8);
                assert_eq!(rh.burst_complete, 1);
                done = true;
            } else {
                assert!(!done, "nothing after the EOF");
                assert_eq!(rh.offset as usize, file.len(), "strictly in order");
                file.extend_from_slice(&r.payload[HEADER_LEN..HEADER_LEN + usize::from(rh.size)]);
            }
        }
        if done {
            break;
        }
    }
    assert!(done);
    let (_, _, entries) = pck::decode(&file).unwrap_or_else(|| panic!("decodes"));
    assert_eq!(entries.len(), v.table.len());
    out.clear();
    s.poll(200_000, &mut out);
    assert!(out.is_empty(), "the burst is over");
}

#[test]
fn nak_codes_are_px4_s() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let code = |s: &mut FtpServer, v: &mut Fake, p| {
        let (h, d) = ask(s, v, p);
        nak_code(&h, &d)
    };
    assert_eq!(
        code(&mut s, &mut v, req(0, 99, 0, 0, &[])),
        Some(Nak::UnknownCommand as u8)
    );
    assert_eq!(
        code(&mut s, &mut v, req(2, 16, 0, 0, b"/")),
        Some(Nak::UnknownCommand as u8)
    );
    let mut big = req(4, op::READ_FILE, 0, 0, &[]);
    big[4] = 240;
    assert_eq!(code(&mut s, &mut v, big), Some(Nak::InvalidDataSize as u8));
    assert_eq!(
        code(
            &mut s,
            &mut v,
            req(6, op::OPEN_FILE_RO, 0, 0, b"/../etc/passwd")
        ),
        Some(Nak::FailFileProtected as u8)
    );
    assert_eq!(
        code(
            &mut s,
            &mut v,
            req(8, op::OPEN_FILE_RO, 0, 0, b"/etc/passwd")
        ),
        Some(Nak::FileNotFound as u8)
    );
    assert_eq!(
        code(&mut s, &mut v, req(10, op::READ_FILE, 0, 0, &[])),
        Some(Nak::InvalidSession as u8)
    );
    assert_eq!(
        code(&mut s, &mut v, req(12, op::TERMINATE_SESSION, 3, 0, &[])),
        Some(Nak::InvalidSession as u8)
    );
    assert_eq!(
        code(
            &mut s,
            &mut v,
            req(14, op::CREATE_FILE, 0, 0, b"/etc/extras/parameters.json")
        ),
        Some(Nak::FailFileProtected as u8)
    );
    assert_eq!(
        code(
            &mut s,
            &mut v,
            req(16, op::REMOVE_FILE, 0, 0, b"/@PARAM/param.pck")
        ),
        Some(Nak::FailFileProtected as u8)
    );
    assert_eq!(
        code(
            &mut s,
            &mut v,
            req(
                18,
                op::OPEN_FILE_RO,
                0,
                0,
                b"@PARAM/param.pck?withdefaults=7"
            )
        ),
        Some(Nak::Fail as u8)
    );
    assert_eq!(
        code(&mut s, &mut v, req(20, op::LIST_DIRECTORY, 0, 0, b"/nope")),
        Some(Nak::FileNotFound as u8)
    );
    assert_eq!(
        code(&mut s, &mut v, req(22, op::LIST_DIRECTORY, 0, 5, b"/")),
        Some(Nak::Eof as u8)
    );
    assert_eq!(s.open_sessions(), 0);
}

#[test]
fn a_repeated_request_gets_the_cached_reply_without_running_twice() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let open = req(40, op::OPEN_FILE_RO, 0, 0, b"/etc/extras/parameters.json");
    let (a, _) = ask(&mut s, &mut v, open);
    // MAVProxy resends the same packet when an ACK is late: same answer, still one session.
    let (b, _) = ask(&mut s, &mut v, open);
    assert_eq!(a, b);
    assert_eq!(s.open_sessions(), 1);
    // A new request (MAVSDK's retry has a new sequence number) is executed.
    let (c, _) = ask(
        &mut s,
        &mut v,
        req(42, op::OPEN_FILE_RO, 0, 0, b"/etc/extras/parameters.json"),
    );
    assert_eq!(
        c.opcode,
        op::ACK,
        "the same owner reopening the same path gets its session back"
    );
    assert_eq!(s.open_sessions(), 1);
}

#[test]
fn sessions_are_bounded_and_expire_on_vehicle_time() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    for k in 0..MAX_SESSIONS as u8 {
        let (h, _) = ask_from(
            &mut s,
            &mut v,
            req(
                0,
                op::OPEN_FILE_RO,
                0,
                0,
                b"etc/extras/component_general.json",
            ),
            (10 + k, 1),
            0,
        );
        assert_eq!(
            (h.opcode, h.session),
            (op::ACK, 0),
            "the client's id, echoed"
        );
    }
    let (h, d) = ask_from(
        &mut s,
        &mut v,
        req(
            0,
            op::OPEN_FILE_RO,
            0,
            0,
            b"etc/extras/component_general.json",
        ),
        (99, 1),
        1_000_000,
    );
    assert_eq!(nak_code(&h, &d), Some(Nak::NoSessionsAvailable as u8));
    // Another client's session is not yours.
    let (h, d) = ask_from(
        &mut s,
        &mut v,
        req(2, op::READ_FILE, 0, 0, &[]),
        (99, 1),
        1_000_000,
    );
    assert_eq!(nak_code(&h, &d), Some(Nak::InvalidSession as u8));
    // After the idle timeout the slots are free again.
    let (h, _) = ask_from(
        &mut s,
        &mut v,
        req(
            4,
            op::OPEN_FILE_RO,
            0,
            0,
            b"etc/extras/component_general.json",
        ),
        (99, 1),
        SESSION_IDLE_US + 2,
    );
    assert_eq!(h.opcode, op::ACK);
    assert_eq!(s.open_sessions(), 1);
}

#[test]
fn a_client_that_names_its_own_session_ids_is_served_from_its_session() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    // MAVProxy picks its own ids and routes replies by them: they are echoed.
    let (h, _) = ask(
        &mut s,
        &mut v,
        req(0, op::OPEN_FILE_RO, 85, 0, b"@PARAM/param.pck"),
    );
    assert_eq!((h.opcode, h.session), (op::ACK, 85));
    let (r, d) = ask(&mut s, &mut v, req(2, op::READ_FILE, 85, 0, &[]));
    assert_eq!((r.opcode, r.session), (op::ACK, 85));
    assert_eq!(&d[..2], &pck::MAGIC.to_le_bytes());
    // A second session of the same client, another id.
    let (h2, _) = ask(
        &mut s,
        &mut v,
        req(4, op::OPEN_FILE_RO, 86, 0, b"etc/extras/parameters.json"),
    );
    assert_eq!((h2.opcode, h2.session), (op::ACK, 86));
    assert_eq!(s.open_sessions(), 2);
    let (r, d) = ask(&mut s, &mut v, req(6, op::READ_FILE, 86, 0, &[]));
    assert_eq!((r.session, d[0]), (86, b'{'));
    // An id it does not hold, while it holds two: refused.
    let (r, d) = ask(&mut s, &mut v, req(8, op::READ_FILE, 3, 0, &[]));
    assert_eq!(nak_code(&r, &d), Some(Nak::InvalidSession as u8));
    let (r, _) = ask(&mut s, &mut v, req(10, op::TERMINATE_SESSION, 85, 0, &[]));
    assert_eq!(r.opcode, op::ACK);
    // Now it holds one: a wrong id is served from it (MAVSDK-style leniency).
    let (r, d) = ask(&mut s, &mut v, req(12, op::READ_FILE, 0, 0, &[]));
    assert_eq!((r.opcode, r.session, d[0]), (op::ACK, 0, b'{'));
}

fn upload_file(entries: &[(&str, f32)]) -> Vec<u8> {
    let mut body = Vec::new();
    for (name, value) in entries {
        body.push(4);
        body.push(((name.len() - 1) as u8) << 4);
        body.extend_from_slice(name.as_bytes());
        body.extend_from_slice(&value.to_le_bytes());
    }
    let mut f = pck::MAGIC.to_le_bytes().to_vec();
    f.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    f.extend_from_slice(&((pck::HEADER_LEN + body.len()) as u16).to_le_bytes());
    f.extend_from_slice(&body);
    f
}

#[test]
fn a_param_pck_upload_sets_the_parameters_and_terminate_says_whether_it_was_whole() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let file = upload_file(&[
        ("MPC_XY_P", 1.95),
        ("NO_SUCH_PARAM", 1.0),
        ("MAV_TYPE", 3.0),
        ("SIM_GPS_USED", 7.0),
    ]);
    let (h, _) = ask(
        &mut s,
        &mut v,
        req(0, op::CREATE_FILE, 0, 0, b"@PARAM/param.pck\0"),
    );
    assert_eq!(h.opcode, op::ACK);
    let mut seq = 2;
    for (i, chunk) in file.chunks(MAX_DATA).enumerate() {
        let (r, d) = ask(
            &mut s,
            &mut v,
            req(seq, op::WRITE_FILE, h.session, (i * MAX_DATA) as u32, chunk),
        );
        assert_eq!(r.opcode, op::ACK);
        assert_eq!(
            u32::from_le_bytes([d[0], d[1], d[2], d[3]]) as usize,
            chunk.len()
        );
        seq += 2;
    }
    let (r, _) = ask(
        &mut s,
        &mut v,
        req(seq, op::TERMINATE_SESSION, h.session, 0, &[]),
    );
    assert_eq!(r.opcode, op::ACK);
    assert_eq!(v.table.get(Param::MpcXyP), ParamValue::Real(1.95));
    // A FLOAT entry for an INT32 parameter is truncated, as PX4 converts it.
    assert_eq!(v.table.get(Param::SimGpsUsed), ParamValue::Int(7));
    assert_eq!(
        v.table.get(Param::MavType),
        ParamValue::Int(2),
        "read-only: skipped"
    );
    let reports: Vec<_> = s.take_reports().collect();
    assert_eq!(
        reports,
        vec![UploadReport {
            applied: 2,
            skipped: 2,
            ok: true
        }]
    );
    // A file cut short: Terminate is refused.
    let file = upload_file(&[("MPC_XY_P", 1.0)]);
    let (h, _) = ask(
        &mut s,
        &mut v,
        req(20, op::CREATE_FILE, 0, 0, b"@PARAM/param.pck"),
    );
    let (r, _) = ask(
        &mut s,
        &mut v,
        req(22, op::WRITE_FILE, h.session, 0, &file[..file.len() - 1]),
    );
    assert_eq!(r.opcode, op::ACK);
    let (r, d) = ask(
        &mut s,
        &mut v,
        req(24, op::TERMINATE_SESSION, h.session, 0, &[]),
    );
    assert_eq!(nak_code(&r, &d), Some(Nak::Fail as u8));
}

#[test]
fn list_directory_and_crc32_describe_the_tree() {
    let (mut s, mut v) = (FtpServer::new(), fake());
    let (h, d) = ask(&mut s, &mut v, req(0, op::LIST_DIRECTORY, 0, 0, b"/"));
    assert_eq!(h.opcode, op::ACK);
    assert_eq!(d, b"D@PARAM\0Detc\0");
    let (_, d) = ask(
        &mut s,
        &mut v,
        req(2, op::LIST_DIRECTORY, 0, 0, b"/etc/extras"),
    );
    let text = String::from_utf8_lossy(&d).into_owned();
    let m = files::metadata();
    assert_eq!(
        text,
        format!(
            "Fcomponent_general.json\t{}\0Fparameters.json\t{}\0",
            m.general.len(),
            m.parameters.len()
        )
    );
    let (_, d) = ask(
        &mut s,
        &mut v,
        req(4, op::LIST_DIRECTORY, 0, 2, b"/etc/extras"),
    );
    assert!(d.is_empty() || d[0] == Nak::Eof as u8);
    let (h, d) = ask(
        &mut s,
        &mut v,
        req(
            6,
            op::CALC_FILE_CRC32,
            0,
            0,
            b"/etc/extras/component_general.json",
        ),
    );
    assert_eq!(h.opcode, op::ACK);
    assert_eq!(u32::from_le_bytes([d[0], d[1], d[2], d[3]]), m.general_crc);
}
