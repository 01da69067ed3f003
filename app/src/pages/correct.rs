//! The analysis page's honest half: what MARS checked and what it could not
//! (with the question for each), and the caregiver's corrections: confirm,
//! dismiss or relabel a detection, set a posture, add a missed hazard,
//! place the person, their goal or the robot, give a doorway's width. Every
//! correction is a plain form POST to `/ui/analyses/{id}/correct`, so it
//! works by keyboard and without JavaScript; with JavaScript, dragging on the
//! photo fills a hazard's box and clicking fills a place.

use crate::components::{Back, Csrf};
use crate::model::SessionInfo;
use leptos::prelude::*;
use mars_core::coverage::{Coverage, CoverageStatus};
use mars_core::hazard::VOCABULARY;
use mars_core::scene::{Category, SceneDescription};

/// Where the pointer on the photo writes: the box being drawn and the point clicked, photo pixels.
#[derive(Debug, Clone, Copy)]
pub struct Marks {
    /// `x0 y0 x1 y1` of the hazard form, as typed or drawn.
    pub rect: [RwSignal<String>; 4],
    /// `x y` of the place form.
    pub point: [RwSignal<String>; 2],
    /// What a press on the photo does: `box` or `point`.
    pub mode: RwSignal<&'static str>,
}

impl Marks {
    /// Empty marks.
    pub fn new() -> Self {
        Marks {
            rect: std::array::from_fn(|_| RwSignal::new(String::new())),
            point: std::array::from_fn(|_| RwSignal::new(String::new())),
            mode: RwSignal::new("box"),
        }
    }
}

impl Default for Marks {
    fn default() -> Self {
        Marks::new()
    }
}

/// A photo pixel as a form value: whole pixels.
pub fn px(v: f64) -> String {
    format!("{:.0}", v.max(0.0))
}

/// One correction form: the kind, the caller's fields and button, and the
/// room's "remember" box when the analysis belongs to a room.
#[component]
fn CorrectForm(
    me: SessionInfo,
    id: i64,
    kind: &'static str,
    remember: bool,
    #[prop(into)] class: String,
    #[prop(into)] label: String,
    children: Children,
) -> impl IntoView {
    view! {
        <form method="post" action=format!("/ui/analyses/{id}/correct") class=format!("correct {class}") aria-label=label>
            <Csrf me/>
            <Back/>
            <input type="hidden" name="kind" value=kind/>
            {children()}
            {remember.then(|| view! {
                <label class="remember"><input type="checkbox" name="remember" value="on" checked/>" remember for this room"</label>
            })}
        </form>
    }
}

fn status_word(s: CoverageStatus) -> &'static str {
    match s {
        CoverageStatus::NothingFound => "checked, nothing found",
        CoverageStatus::Found => "found",
        CoverageStatus::NotCheckable => "could not check",
        CoverageStatus::Answered => "answered by the caregiver",
    }
}

/// What MARS looked for and what it could not check, with the questions.
#[component]
pub fn CoverageCard(
    /// The signed-in user.
    me: SessionInfo,
    /// The analysis.
    id: i64,
    /// Whether answers can be remembered for a room.
    room: bool,
    /// The analysis's coverage.
    coverage: Coverage,
    /// Whether the user may answer the questions.
    can_answer: bool,
    /// Whether the user may correct (and so keep answers for the room).
    can_correct: bool,
) -> impl IntoView {
    let room = room && can_correct;
    let (unchecked, checked): (Vec<_>, Vec<_>) = coverage
        .families
        .iter()
        .cloned()
        .partition(|c| c.status == CoverageStatus::NotCheckable);
    let n = coverage.unresolved.len();
    view! {
        <section class="card coverage" aria-labelledby="coverage-title">
            <h2 id="coverage-title">"What MARS checked"</h2>
            {(n > 0).then(|| view! {
                <p class="banner warn" role="status">
                    {format!("{n} thing{} MARS could not check or tell. What was not seen is not safe: the plan is not accepted until a person answers.", if n == 1 { "" } else { "s" })}
                </p>
            })}
            <h3>"MARS could not check — please check these (" {unchecked.len()} ")"</h3>
            {if unchecked.is_empty() {
                view! { <p>"Every hazard family was checked or answered."</p> }.into_any()
            } else {
                view! {
                    <ul class="unchecked">
                        {unchecked.into_iter().map(|c| {
                            let slug = c.family.slug();
                            let yes = c.family.canonical_label().is_some();
                            view! {
                                <li data-family=slug class:holds=c.can_be_high>
                                    <strong>{c.family.to_string()}</strong>
                                    {c.can_be_high.then_some(" (can be High)")}
                                    ": " {c.detail.clone()} ". "
                                    <span class="question">{c.question.clone()}</span>
                                    {can_answer.then(|| view! {
                                        <CorrectForm me=me.clone() id kind="answer" remember=room class="answer" label=format!("Answer: {}", c.family)>
                                            <input type="hidden" name="family" value=slug/>
                                            {yes.then(|| view! { <button type="submit" name="present" value="yes">"Yes, there is"</button> })}
                                            <button type="submit" name="present" value="no">"No, nothing like that"</button>
                                        </CorrectForm>
                                    })}
                                </li>
                            }
                        }).collect_view()}
                    </ul>
                }.into_any()
            }}
            <h3>"MARS looked for"</h3>
            <ul class="checked">
                {checked.into_iter().map(|c| view! {
                    <li data-family=c.family.slug() data-status=status_word(c.status)>
                        <strong>{c.family.to_string()}</strong> ": " {status_word(c.status)} " — " {c.detail.clone()}
                        {c.confidence.map(|x| format!(" (confidence {x:.2})"))}
                    </li>
                }).collect_view()}
            </ul>
        </section>
    }
}

fn vocabulary_options(selected: Option<&str>) -> impl IntoView {
    VOCABULARY
        .iter()
        .map(|t| {
            let sel = selected == Some(t.label);
            view! { <option value=t.label selected=sel>{t.label}</option> }
        })
        .collect_view()
}

/// The corrections: detections, missed hazards, places, a doorway.
#[component]
pub fn CorrectCard(
    /// The signed-in user.
    me: SessionInfo,
    /// The analysis.
    id: i64,
    /// Whether corrections can be remembered for a room.
    room: bool,
    /// The scene being corrected.
    scene: SceneDescription,
    /// The photo's marks, shared with the overlay.
    marks: Marks,
) -> impl IntoView {
    let photo = scene.image.is_some();
    let (w, h) = scene.image.map_or((0, 0), |i| (i.width_px, i.height_px));
    let user_obj = scene.user.as_ref().and_then(|u| u.object.clone());
    let people =
        scene.objects.iter().any(|o| o.category == Category::Person) || scene.user.is_some();
    let [x0, y0, x1, y1] = marks.rect;
    let [px_, py_] = marks.point;
    let number = move |id: &'static str,
                       name: &'static str,
                       label: &'static str,
                       max: u32,
                       s: RwSignal<String>| {
        view! {
            <label for=id>{label}</label>
            <input id=id name=name type="number" min="0" max=max.to_string() step="1" required
                prop:value=move || s.get() on:input=move |ev| s.set(event_target_value(&ev))/>
        }
    };
    view! {
        <section class="card correct" aria-labelledby="correct-title">
            <h2 id="correct-title">"Correct and complete what MARS saw"</h2>
            <p>"Each correction is yours, with your name and the time, and makes a new version of this analysis: risks, plan and scores are worked out again, the old version is kept."</p>
            <h3>"Detections (" {scene.objects.len()} ")"</h3>
            {if scene.objects.is_empty() {
                view! { <p>"MARS detected nothing in this photo."</p> }.into_any()
            } else {
                view! {
                    <div class="table-wrap">
                    <table class="detections">
                        <thead><tr><th scope="col">"Object"</th><th scope="col">"Seen as"</th><th scope="col">"Correct it"</th></tr></thead>
                        <tbody>
                            {scene.objects.iter().map(|o| {
                                let oid = o.id.to_string();
                                let person = o.category == Category::Person;
                                let source = match &o.caregiver {
                                    Some(p) if p.room_fact.is_some() => format!("from the room, by {}", p.by),
                                    Some(p) => format!("by {}", p.by),
                                    None => match &o.evidence {
                                        Some(e) => format!("named by {}", e.text()),
                                        None => format!("detected, confidence {:.2}", o.confidence.get()),
                                    },
                                };
                                let posture = if user_obj.as_ref() == Some(&o.id) { scene.user_posture() } else { o.attributes.posture.unwrap_or_default() };
                                let (c_oid, d_oid, r_oid) = (oid.clone(), oid.clone(), oid.clone());
                                let person_forms = if person {
                                    let oid = oid.clone();
                                    let assisted = user_obj.as_ref() == Some(&o.id);
                                    let child = o.attributes.child;
                                    let (a_oid, ch_oid) = (oid.clone(), oid.clone());
                                    let assisted_form = (!assisted).then(|| view! {
                                        <CorrectForm me=me.clone() id kind="assisted" remember=false class="assisted" label=format!("{a_oid} is the assisted person")>
                                            <input type="hidden" name="object" value=a_oid.clone()/>
                                            <button type="submit">"This is the assisted person"</button>
                                        </CorrectForm>
                                    });
                                    Some(view! {
                                        {assisted_form}
                                        <CorrectForm me=me.clone() id kind="child" remember=false class="child" label=format!("Whether {ch_oid} is a child")>
                                            <input type="hidden" name="object" value=ch_oid.clone()/>
                                            <input type="hidden" name="child" value=if child { "no" } else { "yes" }/>
                                            <button type="submit">{if child { "Not a child" } else { "A child" }}</button>
                                        </CorrectForm>
                                        <CorrectForm me=me.clone() id kind="posture" remember=false class="posture" label=format!("Set the posture of {oid}")>
                                            <input type="hidden" name="object" value=oid.clone()/>
                                            <select name="posture" aria-label=format!("Posture of {}", oid)>
                                                <option value="lying">"lying on the floor"</option>
                                                <option value="on_floor">"sitting or crouching on the floor"</option>
                                                <option value="sitting">"sitting"</option>
                                                <option value="resting">"resting on a bed or sofa"</option>
                                                <option value="standing">"standing"</option>
                                            </select>
                                            <button type="submit">"Set posture"</button>
                                        </CorrectForm>
                                    })
                                } else {
                                    None
                                };
                                view! {
                                    <tr data-object=oid.clone()>
                                        <th scope="row">{oid.clone()}</th>
                                        <td>{o.label.clone()} " (" {source} ")"
                                            {person.then(|| format!("; posture {}{}{}", serde_json::to_value(posture).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default(),
                                                if o.attributes.child { "; a child" } else { "" },
                                                if user_obj.as_ref() == Some(&o.id) { "; the assisted person" } else { "" }))}
                                        </td>
                                        <td class="forms">
                                            <CorrectForm me=me.clone() id kind="confirm" remember=room class="confirm" label=format!("Confirm {oid}")>
                                                <input type="hidden" name="object" value=c_oid/>
                                                <button type="submit">"Confirm"</button>
                                            </CorrectForm>
                                            <CorrectForm me=me.clone() id kind="dismiss" remember=room class="dismiss" label=format!("Dismiss {oid}")>
                                                <input type="hidden" name="object" value=d_oid.clone()/>
                                                <input name="reason" required maxlength="500" aria-label=format!("Why {d_oid} is wrong") placeholder="why: stair spindles, not knives"/>
                                                <button type="submit">"Dismiss"</button>
                                            </CorrectForm>
                                            <CorrectForm me=me.clone() id kind="relabel" remember=room class="relabel" label=format!("Relabel {oid}")>
                                                <input type="hidden" name="object" value=r_oid.clone()/>
                                                <select name="label" aria-label=format!("What {r_oid} really is")>{vocabulary_options(None)}</select>
                                                <button type="submit">"Relabel"</button>
                                            </CorrectForm>
                                            {person_forms}
                                        </td>
                                    </tr>
                                }
                            }).collect_view()}
                        </tbody>
                    </table>
                    </div>
                }.into_any()
            }}
            {(!scene.dismissed.is_empty()).then(|| view! {
                <h3>"Dismissed (" {scene.dismissed.len()} ")"</h3>
                <ul class="dismissed">
                    {scene.dismissed.iter().map(|d| view! {
                        <li>{format!("{} ({}): {} — by {}{}", d.object.id, d.object.label,
                            d.by.reason.clone().unwrap_or_default(), d.by.by,
                            if d.by.room_fact.is_some() { ", from the room" } else { "" })}</li>
                    }).collect_view()}
                </ul>
            })}
            {(people && scene.user.as_ref().is_some_and(|u| u.object.is_none())).then(|| view! {
                <CorrectForm me=me.clone() id kind="posture" remember=false class="posture" label="Posture of the person">
                    <label for="user-posture">"The person's posture"</label>
                    <select id="user-posture" name="posture">
                        <option value="lying">"lying on the floor"</option>
                        <option value="on_floor">"sitting or crouching on the floor"</option>
                        <option value="sitting">"sitting"</option>
                        <option value="resting">"resting on a bed or sofa"</option>
                        <option value="standing">"standing"</option>
                    </select>
                    <button type="submit">"Set posture"</button>
                </CorrectForm>
            })}
            {photo.then(|| view! {
                <h3>"Add a hazard MARS missed"</h3>
                <p class="hint">"Give its box in photo pixels (" {w} " × " {h} "), or with a mouse or pen drag it on the photo above."</p>
                <CorrectForm me=me.clone() id kind="add" remember=room class="add" label="Add a hazard">
                    <label for="add-label">"What it is"</label>
                    <select id="add-label" name="label">{vocabulary_options(Some("cable"))}</select>
                    <fieldset class="box">
                        <legend>"Box, photo pixels"</legend>
                        {number("add-x0", "x0", "left", w, x0)}
                        {number("add-y0", "y0", "top", h, y0)}
                        {number("add-x1", "x1", "right", w, x1)}
                        {number("add-y1", "y1", "bottom", h, y1)}
                    </fieldset>
                    <button type="submit" id="add-submit">"Add the hazard"</button>
                </CorrectForm>
                <h3>"Place the person, their goal or the robot"</h3>
                <p class="hint">"Give the point on the floor in photo pixels, or click the floor in the photo above (choose “place” there)."</p>
                <CorrectForm me=me.clone() id kind="place" remember=room class="place" label="Place on the floor">
                    <label for="place-what">"What"</label>
                    <select id="place-what" name="what">
                        <option value="person">"the person"</option>
                        <option value="goal">"where the person wants to go"</option>
                        <option value="robot">"the robot"</option>
                    </select>
                    {number("place-x", "x", "x", w, px_)}
                    {number("place-y", "y", "y", h, py_)}
                    <button type="submit" id="place-submit">"Place it"</button>
                </CorrectForm>
                <h3>"A doorway you measured"</h3>
                <CorrectForm me=me.clone() id kind="doorway" remember=room class="doorway" label="A measured doorway">
                    <fieldset class="box">
                        <legend>"The door opening, photo pixels (the box drawn for a hazard is used if you drew one)"</legend>
                        {number("door-x0", "x0", "left", w, x0)}
                        {number("door-y0", "y0", "top", h, y0)}
                        {number("door-x1", "x1", "right", w, x1)}
                        {number("door-y1", "y1", "bottom", h, y1)}
                    </fieldset>
                    <label for="door-width">"Clear width, metres"</label>
                    <input id="door-width" name="width_m" type="number" min="0.2" max="5" step="0.01" required/>
                    <button type="submit">"Add the doorway"</button>
                </CorrectForm>
            })}
        </section>
    }
}

/// A standing fact in words.
fn fact_text(f: &mars_core::room::Fact) -> String {
    use mars_core::room::Fact;
    let b = |b: &[f64; 4]| format!("({:.0}, {:.0})–({:.0}, {:.0}) px", b[0], b[1], b[2], b[3]);
    match f {
        Fact::Hazard { label, box_px } => format!("a {label} at {}", b(box_px)),
        Fact::Doorway { box_px, width_m } => {
            format!("a doorway {width_m:.2} m wide at {}", b(box_px))
        }
        Fact::DismissedRegion {
            label,
            box_px,
            reason,
        } => {
            format!("detections of {label} at {} are wrong: {reason}", b(box_px))
        }
        Fact::PersonPlace { at_px } => format!(
            "the person is usually at ({:.0}, {:.0}) px",
            at_px[0], at_px[1]
        ),
        Fact::Answer { family, present } => format!(
            "{family}: {}",
            if *present {
                "yes, present"
            } else {
                "no, not here"
            }
        ),
    }
}

/// What the analysis's room remembers, each fact removable.
#[component]
pub fn RoomCard(
    /// The signed-in user.
    me: SessionInfo,
    /// The room with its facts.
    room: crate::model::RoomDetail,
) -> impl IntoView {
    let id = room.room.id;
    let can = me.has(crate::model::Role::Caregiver);
    view! {
        <section class="card room" aria-labelledby="room-title">
            <h2 id="room-title">{format!("What the room “{}” remembers ({})", room.room.name, room.facts.len())}</h2>
            <p class="hint">"These apply to every new photo of the room; what they changed in this analysis is marked “from the room”."</p>
            {if room.facts.is_empty() {
                view! { <p>"Nothing yet: tick “remember for this room” on a correction."</p> }.into_any()
            } else {
                view! {
                    <ul class="facts">
                        {room.facts.into_iter().map(|f| view! {
                            <li data-fact=f.id.to_string()>
                                {fact_text(&f.fact)} " — by " {f.created_by.clone()}
                                {can.then(|| view! {
                                    <form method="post" action=format!("/ui/rooms/{id}/facts/{}/remove", f.id) class="inline">
                                        <Csrf me=me.clone()/>
                                        <Back/>
                                        <button type="submit" aria-label=format!("Remove fact {}", f.id)>"Remove"</button>
                                    </form>
                                })}
                            </li>
                        }).collect_view()}
                    </ul>
                }.into_any()
            }}
        </section>
    }
}
