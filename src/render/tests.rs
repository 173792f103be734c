//! Tests of the renderer.

use super::*;

/// Particles at the given centres, radii and speeds along x.
fn particles(list: &[([f64; 3], f64, f64)]) -> ParticleStates {
    ParticleStates {
        positions: list.iter().map(|p| p.0).collect(),
        radii: list.iter().map(|p| p.1).collect(),
        velocities: list.iter().map(|p| [p.2, 0.0, 0.0]).collect(),
        angular_velocities: vec![[0.0; 3]; list.len()],
    }
}

/// The same particles in the opposite order.
fn reversed(state: &ParticleStates) -> ParticleStates {
    let mut state = state.clone();
    state.positions.reverse();
    state.radii.reverse();
    state.velocities.reverse();
    state
}

/// The pixel holding the projection of `p`.
fn pixel_at(image: &Image, view: &View, p: [f64; 3]) -> [u8; 3] {
    let q = view.project(p).unwrap();
    image.pixel(q[0] as u32, q[1] as u32).unwrap()
}

const WHITE: [u8; 3] = [255, 255, 255];

#[test]
fn tiny_scene_renders_and_writes_png() {
    // Looking down −z (eye on +z), x to the right, y up; a 4 × 3 window of 200 × 150 px.
    let view = View::fit(
        [-2.0, -1.5, -1.0],
        [2.0, 1.5, 1.0],
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        200,
        150,
    );
    assert!((view.half_width - 2.1).abs() < 1e-12, "{view:?}");
    // Box corners land inside the picture, and +x is to the right, +y up.
    let right = view.project([2.0, 0.0, 0.0]).unwrap();
    let top = view.project([0.0, 1.5, 0.0]).unwrap();
    assert!(right[0] > 180.0 && right[0] < 200.0, "{right:?}");
    assert!(top[1] > 0.0 && top[1] < 10.0, "{top:?}");

    let slow = [-1.0, 0.0, 0.0];
    let fast = [1.0, 0.0, 0.0];
    let far = [0.0, 0.8, -0.5];
    let near = [0.0, 0.8, 0.5];
    let on_edge = [-1.8, -0.5, 0.0];
    let state = particles(&[
        (slow, 0.2, 0.0),
        (fast, 0.2, 2.0),
        (far, 0.3, 2.0),  // fast (yellow), farther…
        (near, 0.2, 0.0), // …hidden where the slow (purple) near one covers it
        (on_edge, 0.2, 0.0),
    ]);
    // A square wall behind the particles, from x = −1.8 to 1.8 and y = −1.2 to 1.2.
    let wall = Wall::polygon(
        vec![
            [-1.9, -1.3, -0.9],
            [1.7, -1.3, -0.9],
            [1.7, 1.1, -0.9],
            [-1.9, 1.1, -0.9],
        ],
        0,
    );
    let offsets = [[0.1, 0.1, 0.0]];
    let image = render(&state, &[wall], &offsets, &view, None, 1.0);

    assert_eq!((image.width, image.height), (200, 150));
    assert_eq!(image.rgb.len(), 200 * 150 * 3);
    assert_eq!(image.pixel(0, 0), Some(WHITE));
    assert_eq!(image.pixel(199, 149), Some(WHITE));
    assert_eq!(image.pixel(200, 0), None);

    let slow_px = pixel_at(&image, &view, slow);
    let fast_px = pixel_at(&image, &view, fast);
    assert_ne!(slow_px, WHITE);
    assert_ne!(fast_px, WHITE);
    assert_ne!(slow_px, fast_px);
    // Viridis: rest is dark purple (blue > green), the top speed bright yellow.
    assert!(slow_px[2] > slow_px[1] && slow_px[0] < 100, "{slow_px:?}");
    assert!(
        fast_px[0] > 200 && fast_px[1] > 200 && fast_px[2] < 100,
        "{fast_px:?}"
    );

    // The near slow particle hides the far fast one at their common projected centre, but
    // the far one shows around it (it is larger).
    let centre_px = pixel_at(&image, &view, near);
    assert_eq!(centre_px, slow_px);
    let ring_px = pixel_at(&image, &view, [0.25, 0.8, 0.0]);
    assert_ne!(ring_px, WHITE);
    assert!(
        ring_px[0] > ring_px[2] && ring_px[1] > ring_px[2],
        "{ring_px:?}"
    );
    // Depth, not drawing order, decides: reversing the particles changes nothing.
    assert_eq!(
        render(&reversed(&state), &[], &[], &view, Some(2.0), 1.0),
        render(&state, &[], &[], &view, Some(2.0), 1.0)
    );
    // Two interpenetrating spheres side by side at the same depth: each shows on its own
    // side of their intersection, whichever is drawn last.
    let pair = particles(&[
        ([-0.15, -0.8, 0.0], 0.3, 0.0),
        ([0.15, -0.8, 0.0], 0.3, 2.0),
    ]);
    for pair in [reversed(&pair), pair] {
        let image = render(&pair, &[], &[], &view, None, 1.0);
        let left = pixel_at(&image, &view, [-0.1, -0.8, 0.0]);
        let right = pixel_at(&image, &view, [0.1, -0.8, 0.0]);
        assert!(left[2] > left[1] && left[0] < 100, "{left:?}");
        assert!(right[0] > right[2] && right[1] > right[2], "{right:?}");
    }

    // The wall's left edge (x = −1.8 after its offset) is a dark line; inside the wall
    // where there is no particle the background is tinted, outside it stays white.
    let edge_px = pixel_at(&image, &view, [-1.8 + 1e-3, 0.5, -0.9]);
    assert!(edge_px.iter().all(|&c| c < 100), "{edge_px:?}");
    // The same edge is hidden behind the particle in front of it.
    let hidden_px = pixel_at(&image, &view, [-1.8 + 1e-3, -0.5, 0.0]);
    assert!(
        hidden_px
            .iter()
            .zip(slow_px)
            .all(|(&a, b)| a.abs_diff(b) <= 3),
        "{hidden_px:?} vs {slow_px:?}"
    );
    let inside_px = pixel_at(&image, &view, [-1.0, -0.8, -0.9]);
    assert!(
        inside_px != WHITE && inside_px.iter().all(|&c| c > 200),
        "{inside_px:?}"
    );
    assert_eq!(pixel_at(&image, &view, [-1.95, 0.0, 0.0]), WHITE);

    // A fixed max_speed rescales the colours: with a huge one the fast particle looks slow.
    let dim = render(&state, &[], &[], &view, Some(1e9), 1.0);
    assert_eq!(pixel_at(&dim, &view, fast), pixel_at(&dim, &view, slow));

    let path = std::env::temp_dir().join(format!("dem_render_test_{}.png", std::process::id()));
    image.write_png(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(bytes.starts_with(&[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]));
    assert!(bytes.len() > 8 + 25, "{} bytes", bytes.len());

    let missing = std::env::temp_dir()
        .join("dem_render_no_such_folder")
        .join("a.png");
    assert!(matches!(
        image.write_png(&missing),
        Err(DemError::Io { .. })
    ));
    let broken = Image {
        width: 2,
        height: 2,
        rgb: vec![0; 5],
    };
    assert!(matches!(broken.write_png(&path), Err(DemError::Io { .. })));
}

#[test]
fn planes_meshes_tiny_particles_and_bad_views() {
    let view = View::fit([0.0; 3], [1.0; 3], [1.0, 1.0, 1.0], [0.0, 0.0, 1.0], 64, 48);
    // A particle far below a pixel in size still shows.
    let speck = [0.5, 0.5, 0.5];
    let state = particles(&[(speck, 1e-6, 1.0), ([f64::NAN, 0.0, 0.0], 0.1, 1.0)]);
    let floor = Wall::plane([0.5, 0.5, 0.0], [0.0, 0.0, 1.0], 0);
    let mesh = Wall::mesh(vec![[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]], 0);
    let image = render(&state, &[floor.clone(), mesh], &[], &view, None, 0.5);
    assert_ne!(pixel_at(&image, &view, speck), WHITE);
    assert_eq!(image.pixel(0, 0), Some(WHITE));
    // The plane square is drawn only with a positive extent.
    let with_plane = render(&state, std::slice::from_ref(&floor), &[], &view, None, 0.5);
    let without = render(&state, std::slice::from_ref(&floor), &[], &view, None, 0.0);
    assert_ne!(with_plane, without);
    assert_eq!(without, render(&state, &[], &[], &view, None, 0.0));

    // Unusable views give a blank image of their size.
    let bad = View {
        half_width: 0.0,
        ..view
    };
    assert_eq!(
        render(&state, &[], &[], &bad, None, 1.0),
        Image::blank(64, 48)
    );
    let empty = View {
        width_px: 0,
        ..view
    };
    assert_eq!(render(&state, &[], &[], &empty, None, 1.0).rgb.len(), 0);
    // Degenerate directions fall back to usable axes.
    let odd = View::fit([0.0; 3], [1.0; 3], [0.0; 3], [0.0; 3], 10, 10);
    assert!(
        odd.project([1.0, 1.0, 1.0])
            .unwrap()
            .iter()
            .all(|c| c.is_finite())
    );
}

#[test]
fn viridis_matches_reference_points() {
    // matplotlib's viridis at 0, 0.25, 0.5, 0.75, 1.
    let reference = [
        (0.0, [0.267, 0.005, 0.329]),
        (0.25, [0.230, 0.322, 0.546]),
        (0.5, [0.128, 0.567, 0.551]),
        (0.75, [0.369, 0.789, 0.383]),
        (1.0, [0.993, 0.906, 0.144]),
    ];
    for (t, expected) in reference {
        let got = viridis(t);
        for a in 0..3 {
            assert!((got[a] - expected[a]).abs() < 0.025, "t = {t}: {got:?}");
        }
    }
}

/// Pixels that differ between two images of the same size.
fn differences(a: &Image, b: &Image) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 0..a.height {
        for x in 0..a.width {
            if a.pixel(x, y) != b.pixel(x, y) {
                out.push((x, y));
            }
        }
    }
    out
}

fn inside(r: legend::Rect, (x, y): (u32, u32)) -> bool {
    x >= r.x && x < r.x + r.width && y >= r.y && y < r.y + r.height
}

#[test]
fn the_legend_shows_the_colour_scale_with_its_units_and_the_time() {
    let view = View::fit(
        [-2.0, -1.5, -1.0],
        [2.0, 1.5, 1.0],
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        1200,
        900,
    );
    let state = particles(&[([1.0, 0.0, 0.0], 0.3, 2.0), ([-1.0, 0.0, 0.0], 0.3, 0.5)]);
    let scene = render(&state, &[], &[], &view, None, 1.0);
    // The scale render used: the fastest particle's speed, or the given one.
    assert_eq!(speed_scale(&state, None), 2.0);
    assert_eq!(speed_scale(&state, Some(5.0)), 5.0);
    assert_eq!(speed_scale(&particles(&[([0.0; 3], 0.1, 0.0)]), None), 1.0);
    let legend = Legend::speed(speed_scale(&state, None), Some(0.25));
    let mut image = scene.clone();
    image.draw_legend(&legend);
    assert_ne!(image, scene);

    let layout = legend::layout(&legend, 1200, 900);
    assert_eq!(layout.scale, 3);
    assert_eq!(layout.title.2, "speed (m/s)");
    assert_eq!(layout.labels[0].2, "0");
    assert_eq!(layout.labels[1].2, "2.00");
    assert_eq!(
        layout.time.as_ref().map(|t| t.2.as_str()),
        Some("t = 0.2500 s")
    );
    // The bar runs through the colour map, dark purple on the left to yellow on the right.
    let bar = layout.bar;
    assert!(bar.width >= 64 * 3 && bar.height == 15, "{bar:?}");
    for row in [bar.y, bar.y + bar.height / 2, bar.y + bar.height - 1] {
        for i in 0..bar.width {
            let t = (f64::from(i) + 0.5) / f64::from(bar.width);
            assert_eq!(
                image.pixel(bar.x + i, row),
                Some(viridis(t).map(to_byte)),
                "{i}"
            );
        }
    }
    let left = image.pixel(bar.x, bar.y).unwrap();
    let right = image.pixel(bar.x + bar.width - 1, bar.y).unwrap();
    assert!(left[2] > left[1] && left[0] < 100, "{left:?}");
    assert!(
        right[0] > 200 && right[1] > 200 && right[2] < 100,
        "{right:?}"
    );
    // Text is drawn where each line goes: dark pixels in the box of the title, of each label
    // and of the time.
    let lines = [
        layout.title.clone(),
        layout.labels[0].clone(),
        layout.labels[1].clone(),
    ]
    .into_iter()
    .chain(layout.time.clone());
    for (x, y, text) in lines {
        let r = legend::Rect {
            x,
            y,
            width: font::text_width(&text, 3),
            height: font::GLYPH_HEIGHT * 3,
        };
        let dark = (r.y..r.y + r.height)
            .flat_map(|j| (r.x..r.x + r.width).map(move |i| (i, j)))
            .filter(|&(i, j)| image.pixel(i, j).is_some_and(|p| p.iter().all(|&c| c < 60)))
            .count();
        assert!(dark > 20 * text.len(), "{text:?}: {dark} dark pixels");
    }
    // Nothing changes outside the panel, and the panel lies in the top-left corner.
    let panel = layout.panel;
    assert!(
        panel.x + panel.width < 600 && panel.y + panel.height < 300,
        "{panel:?}"
    );
    assert!(
        differences(&scene, &image)
            .into_iter()
            .all(|p| inside(panel, p))
    );

    // Another time changes the picture, only in the time line.
    let mut later = scene.clone();
    later.draw_legend(&Legend::speed(2.0, Some(0.5)));
    let changed = differences(&image, &later);
    assert!(!changed.is_empty());
    let (tx, ty, text) = layout.time.clone().unwrap();
    let time_box = legend::Rect {
        x: tx,
        y: ty,
        width: font::text_width(&text, 3),
        height: font::GLYPH_HEIGHT * 3,
    };
    assert!(changed.into_iter().all(|p| inside(time_box, p)));
    // Another scale changes the labels; no time, no time line.
    let mut faster = scene.clone();
    faster.draw_legend(&Legend::speed(4.0, Some(0.25)));
    assert_ne!(faster, image);
    assert_eq!(
        legend::layout(&Legend::speed(4.0, None), 1200, 900).time,
        None
    );
    // A small image gets the smallest font; a tiny one is clipped, not out of bounds.
    assert_eq!(legend::layout(&legend, 200, 150).scale, 1);
    let mut tiny = Image::blank(8, 6);
    tiny.draw_legend(&legend);
    assert_eq!(tiny.rgb.len(), 8 * 6 * 3);
}

#[test]
fn legend_numbers_and_the_font() {
    let value = legend::format_value;
    assert_eq!(value(0.0), "0");
    assert_eq!(value(2.4567), "2.46");
    assert_eq!(value(24.567), "24.6");
    assert_eq!(value(1234.6), "1235");
    assert_eq!(value(0.012345), "0.0123");
    assert_eq!(value(1.2345e-5), "1.23e-5");
    assert_eq!(value(123456.0), "1.23e5");
    let time = legend::format_time;
    assert_eq!(time(0.25), "0.2500");
    assert_eq!(time(12.0), "12.0000");
    assert_eq!(time(0.0), "0.0000");
    assert_eq!(time(1.234e-4), "1.23e-4");
    // Every glyph is 7 rows of 5 columns; every character the legend writes has its own glyph.
    for (c, rows) in font::GLYPHS {
        assert!(
            rows.iter()
                .all(|r| r.chars().count() == 5 && r.chars().all(|b| b == ' ' || b == '#')),
            "{c:?}"
        );
    }
    let question = font::glyph('?');
    for c in "t = 0123456789.e-+ s speed (m/s) ABCXYZ abcxyz%".chars() {
        assert!(c == '?' || font::glyph(c) != question, "{c:?} has no glyph");
    }
    assert_eq!(font::glyph('€'), question);
    assert_eq!(font::text_width("ab", 2), 11 * 2);
}
