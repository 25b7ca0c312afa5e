//! The agent's response to each key (issue 15, defect 4): in a shared
//! trial the pad shows, under each key, what the agent does if that key is
//! pressed (the key is the agent's input), and what it then does is what
//! the page said, step after step, in headless Chromium.

use fantoccini::key::Key;

use crate::browser_play::start;
use crate::browser_support::Browser;
use crate::support::with_platform;
use crate::web::wait_for_samples;

#[test]
fn the_pad_shows_the_agents_response_to_each_key_and_the_agent_does_that() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        let id = start(&b, &p.web, "Di", "start-shared", "playing").await;
        let keys = [
            (Key::Left, 0),
            (Key::Up, 2),
            (Key::Right, 1),
            (Key::Down, 3),
        ];
        let shown = |a: i64| {
            format!("document.querySelector('#pad button[data-a=\"{a}\"] .resp').dataset.action")
        };
        for step in 0..8_u32 {
            b.until(&format!(
                "tandem.Play.waiting === {step} || tandem.Play.ended"
            ))
            .await;
            if b.eval("tandem.Play.ended").await == true {
                break;
            }
            if step == 0 {
                // The "press nothing" line and the pad's · agree.
                let none = b.eval(&shown(-1)).await;
                let said = b.text("agent-now").await;
                let arrow = ["←", "→", "↑", "↓"][none.as_str().unwrap().parse::<usize>().unwrap()];
                assert!(said.starts_with(arrow), "{said} vs {none}");
            }
            let (key, index) = keys[step as usize % keys.len()];
            let response: i32 = b
                .until(&shown(index))
                .await
                .as_str()
                .unwrap()
                .parse()
                .unwrap();
            b.press(key).await;
            let steps = wait_for_samples(&p.channel, &id, step as usize + 1).await;
            let s = &steps[step as usize];
            assert_eq!(
                i32::from(tandem_proto::action_index(s.human_action())),
                index as i32
            );
            assert_eq!(
                i32::from(tandem_proto::action_index(s.agent_action())),
                response,
                "step {step}: the pad said the agent answers key {index} with {response}"
            );
        }
        b.close().await;
    });
}
