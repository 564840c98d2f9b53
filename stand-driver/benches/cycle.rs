//! Closed-loop cycle rate: one SET_DUTY plus one GET_VALUES_SELECTIVE round trip to the
//! virtual ESC over a pseudo-terminal, as a speed controller runs it, the former two-write
//! form (the baseline) against the server's one-write form.
//!
//! With 115200-baud pacing the wire bounds the rate: SET_DUTY is 10 bytes, the request 10,
//! the reply (eRPM, motor current, fault code: the server's per-cycle fields) 19, so 39
//! bytes × 10 bits = 3.39 ms, i.e. ≤ 295 cycles/s. Unpaced, the pty and the two event loops
//! are the limit.
//!
//! `cargo bench -p stand-driver --bench cycle`: divan's throughput column is cycles/s.
//! Measured on the shared 2-core box (one run, both forms back to back, full-duplex pacer):
//! paced, median 3.62 ms for both (the wire's 3.39 ms + 0.23 ms; ≈ 276 cycles/s back to
//! back, and the server's loop overlaps the round trip with its wait for the tick);
//! unpaced, median 71 µs one-write against 80 µs two-write (0.89×).

use divan::Bencher;
use divan::counter::ItemsCount;
use stand_driver::client::VescClient;
use stand_driver::protocol::vesc::fields;
use stand_driver::sim::{Pacing, VirtualRig, VirtualRigConfig};
use stand_driver::transport::Address;

fn main() {
    divan::main();
}

const MASK: u32 = fields::AVG_MOTOR_CURRENT | fields::ERPM | fields::FAULT;

struct Fixture {
    rt: tokio::runtime::Runtime,
    client: VescClient,
    _rig: VirtualRig,
}

fn fixture(paced: bool) -> Fixture {
    let mut cfg = VirtualRigConfig::preset("15x8", 1).expect("preset");
    if paced {
        cfg.pacing = Some(Pacing {
            esc_baud: 115_200,
            board_baud: 921_600,
        });
    }
    let rig = VirtualRig::spawn(cfg).expect("virtual rig");
    let path = rig.serve_esc_pty().expect("pty");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let addr: Address = format!("pty:{}", path.display()).parse().expect("address");
    let client = rt.block_on(async {
        let link = addr.open().await.expect("open pty");
        let mut c = VescClient::new(link);
        // Warm up: the first exchange proves the link works.
        c.get_values_selective(MASK).await.expect("first reply");
        c
    });
    Fixture {
        rt,
        client,
        _rig: rig,
    }
}

/// The former cycle, the baseline: SET_DUTY and the request as two writes, then the reply.
#[divan::bench(args = [false, true], sample_count = 30, sample_size = 20)]
fn two_writes_then_reply(bencher: Bencher, paced: bool) {
    let mut f = fixture(paced);
    let mut duty = 0.0;
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        // A small varying duty keeps the motor nearly still (it is a protocol benchmark).
        duty = if duty > 0.0 { 0.0 } else { 0.02 };
        f.rt.block_on(async {
            f.client.set_duty(duty).await.expect("set duty");
            f.client.get_values_selective(MASK).await.expect("values")
        })
    });
    f.rt.block_on(async {
        let _ = f.client.set_duty(0.0).await;
    });
}

/// The server's cycle: SET_DUTY and the request in one write, the reply collected next
/// (back to back here, so this is the round trip; the server overlaps it with its wait
/// for the next tick).
#[divan::bench(args = [false, true], sample_count = 30, sample_size = 20)]
fn one_write_then_reply(bencher: Bencher, paced: bool) {
    let mut f = fixture(paced);
    let mut duty = 0.0;
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        duty = if duty > 0.0 { 0.0 } else { 0.02 };
        f.rt.block_on(async {
            f.client
                .set_duty_and_request(duty, MASK, true)
                .await
                .expect("send");
            f.client.receive_values_selective().await.expect("values")
        })
    });
    f.rt.block_on(async {
        let _ = f.client.set_duty(0.0).await;
    });
}
