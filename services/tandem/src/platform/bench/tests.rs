//! Unit tests of `bench`.

use super::*;

#[test]
fn a_process_cpu_time_is_its_user_and_system_ticks_after_its_name() {
    // A name with spaces and parentheses; utime 250 and stime 30 ticks,
    // and the children's (cutime, cstime) 7 and 9, which are not its own.
    let stat = "4242 (tandem (a) b) S 1 4242 4242 0 -1 4194560 1523 0 0 0 250 30 7 9 20 0 12 0 993 1000 200";
    let seconds = cpu_of_stat(stat).unwrap();
    assert!((seconds - 2.8).abs() < 1e-12, "{seconds}");
    assert!(cpu_of_stat("4242 (tandem) S 1 2").is_err(), "a short line");
    assert!(cpu_of_stat("no name at all").is_err());
}

#[test]
fn this_process_cpu_time_is_read_and_grows() {
    let pid = std::process::id();
    let before = cpu_seconds(pid).unwrap();
    // Work until the kernel's clock has charged at least one tick.
    let mut x = 0u64;
    while cpu_seconds(pid).unwrap() <= before {
        for i in 0..1_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
    }
    assert!(x != 1, "the work is not optimised away");
    assert!(cpu_seconds(pid).unwrap() > before);
}
