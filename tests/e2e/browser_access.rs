//! Accessibility of the play page in headless Chromium: the grid's cell
//! kinds stay apart in lightness with normal colour vision and the common
//! deficiencies (simulated here, not by the page), obstacles and shadowed
//! cells carry patterns, text on the grid reaches WCAG AA, each step is
//! announced to a screen reader, and the end summary is a dialog that takes
//! the focus.

use fantoccini::key::Key;
use serde_json::Value;

use crate::browser_play::start;
use crate::browser_support::{Browser, stop_trial};
use crate::support::with_platform;

/// Machado, Oliveira and Fernandes (2009), severity 1, on linear RGB.
const DEFICIENCIES: [(&str, [[f64; 3]; 3]); 4] = [
    (
        "normal",
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    (
        "deuteranopia",
        [
            [0.367322, 0.860646, -0.227968],
            [0.280085, 0.672501, 0.047413],
            [-0.011820, 0.042940, 0.968881],
        ],
    ),
    (
        "protanopia",
        [
            [0.152286, 1.052583, -0.204868],
            [0.114503, 0.786281, 0.099216],
            [-0.003882, -0.048116, 1.051998],
        ],
    ),
    (
        "tritanopia",
        [
            [1.255528, -0.076749, -0.178779],
            [-0.078411, 0.930809, 0.147602],
            [0.004733, 0.691367, 0.303900],
        ],
    ),
];

/// `#rrggbb` as linear RGB (WCAG 2).
fn linear(colour: &Value) -> [f64; 3] {
    let hex = colour.as_str().unwrap().trim_start_matches('#');
    let channel = |i: usize| {
        let c = f64::from(u8::from_str_radix(&hex[i..i + 2], 16).unwrap()) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    [channel(0), channel(2), channel(4)]
}

/// Relative luminance of `colour` as seen through `m`.
fn luminance(colour: &Value, m: &[[f64; 3]; 3]) -> f64 {
    let rgb = linear(colour);
    let seen: Vec<f64> = m
        .iter()
        .map(|row| (0..3).map(|j| row[j] * rgb[j]).sum::<f64>().clamp(0.0, 1.0))
        .collect();
    0.2126 * seen[0] + 0.7152 * seen[1] + 0.0722 * seen[2]
}

fn contrast(a: &Value, b: &Value, m: &[[f64; 3]; 3]) -> f64 {
    let (a, b) = (luminance(a, m), luminance(b, m));
    (a.max(b) + 0.05) / (a.min(b) + 0.05)
}

/// How many colours a 16 × 16 px box at a cell's centre holds when every
/// cell is of each kind (a plain fill is one).
const PATTERNS: &str = "(() => {
  const c = document.createElement('canvas');
  c.style.width = '468px';
  document.body.appendChild(c);
  const t = tandem.Play.trial, n = t.n_c * t.n_r, out = {};
  for (const kind of ['empty', 'subgoal', 'shadowed', 'full']) {
    const frame = { sector: 0, ring: 0, payload: 0, trees: Array(n).fill(0), cells: Array(n).fill(kind), pose: null };
    tandem.Grid.draw(c, t, frame, null, null, null);
    const [x, y] = tandem.Grid.centre(tandem.Grid.geometry(468, t), 2, t.n_r - 1);
    const k = window.devicePixelRatio || 1;
    const d = c.getContext('2d').getImageData(Math.round((x - 8) * k), Math.round((y - 8) * k), Math.round(16 * k), Math.round(16 * k)).data;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    out[kind] = seen.size;
  }
  c.remove();
  return out;
})()";

#[test]
fn the_grid_reads_in_common_colour_deficiencies_and_steps_are_announced() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        start(&b, &p.web, "Gil", "start-manual", "playing").await;
        let colours = b.eval("tandem.Grid.colours").await;
        let kinds = ["empty", "subgoal", "shadowed", "full"];
        for (vision, m) in &DEFICIENCIES {
            for (i, a) in kinds.iter().enumerate() {
                for c in &kinds[i + 1..] {
                    let ratio = contrast(&colours[a], &colours[c], m);
                    assert!(ratio >= 1.5, "{vision}: {a} against {c} {ratio:.2}");
                }
            }
        }
        let normal = &DEFICIENCIES[0].1;
        let counts = b.eval("tandem.Grid.countInk").await;
        for kind in kinds {
            let ratio = contrast(&counts[kind], &colours[kind], normal);
            assert!(ratio >= 4.5, "tree count on {kind}: {ratio:.2}");
        }
        let white = Value::from("#ffffff");
        let sectors = contrast(&b.eval("tandem.Grid.sectorInk").await, &white, normal);
        assert!(sectors >= 4.5, "sector numbers {sectors:.2}");
        let storage = contrast(
            &b.eval("tandem.Grid.storageInk").await,
            &colours["storage"],
            normal,
        );
        assert!(storage >= 4.5, "storage label {storage:.2}");

        // Shadowed cells and obstacles carry a pattern; the others are plain.
        let patterns = b.eval(PATTERNS).await;
        assert_eq!(patterns["empty"], 1, "{patterns}");
        assert_eq!(patterns["subgoal"], 1, "{patterns}");
        assert!(patterns["shadowed"].as_u64().unwrap() > 1, "{patterns}");
        assert!(patterns["full"].as_u64().unwrap() > 1, "{patterns}");

        // A step is announced in a polite live region.
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Left).await;
        let said = b
            .until("document.getElementById('sr-step').textContent.startsWith('Step 1:') && document.getElementById('sr-step').textContent")
            .await;
        assert!(said.as_str().unwrap().contains("left"), "{said}");
        assert_eq!(
            b.eval("document.getElementById('sr-step').getAttribute('aria-live')")
                .await,
            "polite"
        );

        // The summary is a modal dialog and has the focus.
        stop_trial(&b).await;
        assert_eq!(b.eval("document.activeElement.id").await, "summary-dialog");
        assert_eq!(
            b.eval("document.activeElement.getAttribute('role') + ' ' + document.activeElement.getAttribute('aria-modal')")
                .await,
            "dialog true"
        );
        b.screenshot("accessible-summary").await;
        b.close().await;
    });
}
