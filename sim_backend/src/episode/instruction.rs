//! Instructions that describe a route the way people give directions: the room left, the turns
//! into the rooms that follow, the doors, furniture passed, and where to stop. Phrasing is
//! drawn from the tables below, so the language varies from one episode to the next.

use rand::{Rng, RngExt};

use super::route::{Route, Turn};
use crate::Scene;

/// Turning before setting off, by the turn onto the path.
const TURN_AROUND: &[&str] = &[
    "turn around",
    "turn around first",
    "face the other way",
    "spin around",
];
const TURN_SIDE: &[&str] = &["turn {dir}", "make a {dir} turn", "turn to your {dir}"];

/// Leaving the first room.
const LEAVE: &[&str] = &[
    "leave the {room}",
    "exit the {room}",
    "walk out of the {room}",
    "head out of the {room}",
    "go out of the {room}",
    "step out of the {room}",
];
const LEAVE_DOOR: &[&str] = &[
    "go through the door of the {room}",
    "walk out the door of the {room}",
    "leave the {room} through the door",
];
const LEAVE_PAST: &[&str] = &[
    "walk past the {thing} and leave the {room}",
    "go past the {thing} and out of the {room}",
];

/// Entering a room, by the turn on entering.
const ENTER_SIDE: &[&str] = &[
    "turn {dir} into the {room}",
    "take a {dir} into the {room}",
    "make a {dir} into the {room}",
    "go {dir} into the {room}",
    "bear {dir} into the {room}",
    "hang a {dir} into the {room}",
];
const ENTER_STRAIGHT: &[&str] = &[
    "go straight into the {room}",
    "continue into the {room}",
    "walk straight ahead into the {room}",
    "keep going into the {room}",
    "enter the {room}",
    "carry on into the {room}",
];
const ENTER_DOOR: &[&str] = &[
    "pass through the doorway into the {room}",
    "go through the door into the {room}",
    "walk through the door to the {room}",
];
const ENTER_BACK: &[&str] = &["turn back into the {room}", "double back into the {room}"];

/// Crossing a room on the way to another.
const CROSS: &[&str] = &["and walk through it", "and cross it", "and keep walking"];
const CROSS_PAST: &[&str] = &[
    "past the {thing}",
    "and go past the {thing}",
    "and walk by the {thing}",
];

/// Stopping.
const STOP_AT: &[&str] = &[
    "stop next to the {thing}",
    "stop by the {thing}",
    "wait beside the {thing}",
    "stop in front of the {thing}",
    "come to a halt near the {thing}",
    "stand next to the {thing}",
    "halt by the {thing}",
    "stop when you reach the {thing}",
    "stop close to the {thing}",
    "wait near the {thing}",
];
const STOP_IN: &[&str] = &[
    "stop in the middle of the {room}",
    "stop once you are in the {room}",
    "wait in the {room}",
    "stop inside the {room}",
];

/// Between clauses.
const JOIN: &[&str] = &[
    ", then ",
    " and ",
    ". Then ",
    ", and then ",
    ". Next, ",
    ". After that, ",
];

/// Every table of phrasings, for counting them.
const TABLES: &[&[&str]] = &[
    TURN_AROUND,
    TURN_SIDE,
    LEAVE,
    LEAVE_DOOR,
    LEAVE_PAST,
    ENTER_SIDE,
    ENTER_STRAIGHT,
    ENTER_DOOR,
    ENTER_BACK,
    CROSS,
    CROSS_PAST,
    STOP_AT,
    STOP_IN,
    JOIN,
];

/// How many sentence patterns the writer draws from.
pub fn pattern_count() -> usize {
    TABLES.iter().map(|t| t.len()).sum()
}

/// Words filled into a pattern.
#[derive(Debug, Default, Clone, Copy)]
struct Fill<'a> {
    room: &'a str,
    dir: &'a str,
    thing: &'a str,
}

fn pick<'t>(rng: &mut impl Rng, table: &[&'t str]) -> &'t str {
    table[rng.random_range(0..table.len())]
}

fn fill(pattern: &str, f: Fill<'_>) -> String {
    pattern
        .replace("{room}", f.room)
        .replace("{dir}", f.dir)
        .replace("{thing}", f.thing)
}

fn side(turn: Turn) -> &'static str {
    if turn == Turn::Left { "left" } else { "right" }
}

/// Writes the instruction for `route` in `scene`.
pub fn write(scene: &Scene, route: &Route, rng: &mut impl Rng) -> String {
    let room_word = |r: usize| room_word(&scene.rooms[r].category);
    let thing = |o: usize| {
        let o = &scene.objects[o];
        format!("{} {}", o.colour.to_lowercase(), o.category.to_lowercase())
    };
    let mut clauses: Vec<String> = Vec::new();
    let Some(first) = route.legs.first() else {
        return String::from("Stop here.");
    };

    match route.start_turn {
        Turn::Around => clauses.push(pick(rng, TURN_AROUND).to_owned()),
        Turn::Left | Turn::Right => clauses.push(fill(
            pick(rng, TURN_SIDE),
            Fill {
                dir: side(route.start_turn),
                ..Fill::default()
            },
        )),
        Turn::Straight => {}
    }
    let start_room = room_word(first.room);
    let through_door = route.legs.get(1).is_some_and(|l| l.door.is_some());
    let leave = match first.landmark {
        Some(o) if rng.random_bool(0.3) => fill(
            pick(rng, LEAVE_PAST),
            Fill {
                room: &start_room,
                thing: &thing(o),
                ..Fill::default()
            },
        ),
        _ if through_door && rng.random_bool(0.4) => fill(
            pick(rng, LEAVE_DOOR),
            Fill {
                room: &start_room,
                ..Fill::default()
            },
        ),
        _ => fill(
            pick(rng, LEAVE),
            Fill {
                room: &start_room,
                ..Fill::default()
            },
        ),
    };
    clauses.push(leave);

    let last = route.legs.len() - 1;
    for (k, leg) in route.legs.iter().enumerate().skip(1) {
        let room = room_word(leg.room);
        let f = Fill {
            room: &room,
            dir: side(leg.turn),
            ..Fill::default()
        };
        let mut clause = match leg.turn {
            Turn::Left | Turn::Right => fill(pick(rng, ENTER_SIDE), f),
            Turn::Around => fill(pick(rng, ENTER_BACK), f),
            Turn::Straight if leg.door.is_some() && rng.random_bool(0.5) => {
                fill(pick(rng, ENTER_DOOR), f)
            }
            Turn::Straight => fill(pick(rng, ENTER_STRAIGHT), f),
        };
        if k < last && leg.length_m > 1.5 {
            let cross = match leg.landmark {
                Some(o) => fill(
                    pick(rng, CROSS_PAST),
                    Fill {
                        thing: &thing(o),
                        ..f
                    },
                ),
                None => pick(rng, CROSS).to_owned(),
            };
            clause.push(' ');
            clause.push_str(&cross);
        }
        clauses.push(clause);
    }

    let goal_room = room_word(route.legs[last].room);
    let stop = match route.goal_object {
        Some(o) => {
            let mut s = fill(
                pick(rng, STOP_AT),
                Fill {
                    thing: &thing(o),
                    ..Fill::default()
                },
            );
            if rng.random_bool(0.5) {
                s.push_str(" in the ");
                s.push_str(&goal_room);
            }
            s
        }
        None => fill(
            pick(rng, STOP_IN),
            Fill {
                room: &goal_room,
                ..Fill::default()
            },
        ),
    };
    clauses.push(stop);

    let mut text = String::new();
    for (i, clause) in clauses.iter().enumerate() {
        if i > 0 {
            text.push_str(pick(rng, JOIN));
        }
        text.push_str(clause);
    }
    text.push('.');
    capitalise_sentences(&text)
}

/// A room category as an instruction says it: `living_room` or `Living Room` as `living room`.
fn room_word(category: &str) -> String {
    let word = category.trim().replace('_', " ").to_lowercase();
    if word.is_empty() {
        "room".to_owned()
    } else {
        word
    }
}

fn capitalise_sentences(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut upper = true;
    for ch in text.chars() {
        if upper && ch.is_alphabetic() {
            out.extend(ch.to_uppercase());
            upper = false;
        } else {
            out.push(ch);
        }
        if ch == '.' {
            upper = true;
        }
    }
    out
}
