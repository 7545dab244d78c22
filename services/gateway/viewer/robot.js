"use strict";
// The viewer's robot view: the rendered replay in step with the plan video, the commanded joints against their
// limits, the end effector, the IK report per waypoint, the collision summary and the calibration. The page calls
// lvpRobot.show(plan, download, blobUrl) once a plan's results are in, and lvpRobot.reset() when another opens;
// a plan without robot commands keeps the view hidden.
(() => {
  const $ = (id) => document.getElementById(id);
  const charts = [];
  const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];
  let unsync = () => {};

  function reset() {
    charts.splice(0).forEach((chart) => chart.destroy());
    unsync();
    unsync = () => {};
    $("robot").hidden = true;
    $("replay").removeAttribute("src");
  }

  function lineChart(canvas, series, yTitle, y, limits = []) {
    // series: [{label, points: [{x, y}]}]; limits: y values drawn as dashed lines across the plot.
    const xs = series.flatMap((s) => s.points.map((p) => p.x));
    const [x0, x1] = [Math.min(...xs), Math.max(...xs)];
    const datasets = series.map((s, i) => ({
      label: s.label, data: s.points, borderColor: COLOURS[i % COLOURS.length], borderWidth: 1.5, pointRadius: 0,
    }));
    for (const value of limits) {
      datasets.push({ label: "limit", limit: true, data: [{ x: x0, y: value }, { x: x1, y: value }],
                      borderColor: "#a00", borderDash: [6, 4], borderWidth: 1, pointRadius: 0 });
    }
    const chart = new Chart(canvas, {
      type: "line",
      data: { datasets },
      options: {
        animation: false, responsive: false,
        plugins: { legend: { labels: { filter: (item, data) => !data.datasets[item.datasetIndex].limit } } },
        scales: { x: { type: "linear", title: { display: true, text: "video time (s)" } },
                  y: { title: { display: true, text: yTitle }, ...y } },
      },
    });
    charts.push(chart);
    canvas.dataset.series = String(series.length);
    return chart;
  }

  function sync(video, replay) {
    // The replay follows the plan video: same time, playing when it plays.
    const follow = () => {
      if (Math.abs(replay.currentTime - video.currentTime) > 0.04) replay.currentTime = video.currentTime;
      if (video.paused !== replay.paused) (video.paused ? replay.pause() : replay.play().catch(() => {}));
    };
    const events = ["timeupdate", "seeked", "seeking", "play", "pause"];
    events.forEach((name) => video.addEventListener(name, follow));
    return () => events.forEach((name) => video.removeEventListener(name, follow));
  }

  function plots(commands) {
    const points = commands.points.filter((p) => p.video_time !== null);
    const limits = commands.limits.joints;
    const joint = (value) => commands.joint_names.map((name, j) => ({
      label: name, points: points.map((p) => ({ x: p.video_time, y: value(p, j, limits[j]) })),
    }));
    lineChart($("joint-positions"), joint((p, j, l) => (p.positions[j] - l.lower) / (l.upper - l.lower)),
              "position, 0 = lower limit, 1 = upper", { min: -0.05, max: 1.05 }, [0, 1]);
    lineChart($("joint-velocities"), joint((p, j, l) => p.velocities[j] / l.max_velocity),
              "velocity / limit", { min: -1.05, max: 1.05 }, [-1, 1]);
    const following = commands.points.map((p, i) => [p, i]).filter(([p]) => p.video_time !== null);
    const ee = commands.end_effector;
    if (ee.kind === "parallel_gripper") {
      $("ee-title").textContent = "Gripper width";
      lineChart($("end-effector"), [{ label: "width (m)", points: following.map(([p, i]) => ({ x: p.video_time,
                y: ee.width[i] })) }], "m", { min: 0, max: ee.max_width * 1.05 }, [0, ee.max_width]);
    } else {
      $("ee-title").textContent = "Inspire hand motors";
      lineChart($("end-effector"), ee.motor_names.map((name, m) => ({ label: name, points: following.map(
                ([p, i]) => ({ x: p.video_time, y: ee.commands[i][m] })) })), "command, 1 = open",
                { min: -0.05, max: 1.05 }, [0, 1]);
    }
    const waypoints = commands.ik.waypoints;
    lineChart($("ik"), [
      { label: "position residual (mm)", points: waypoints.map((w) => ({ x: w.video_time, y: 1000 * w.position_error })) },
      { label: "rotation residual (deg)", points: waypoints.map((w) => ({ x: w.video_time,
        y: w.rotation_error * 180 / Math.PI })) },
    ], "residual", { min: 0 });
    const reached = waypoints.filter((w) => w.reached).length;
    const missed = waypoints.filter((w) => !w.reached).map((w) => w.frame);
    $("ik-caption").textContent = `${reached} of ${waypoints.length} waypoints reached (tolerance ` +
      `${1000 * commands.ik.position_tolerance} mm, ${(commands.ik.rotation_tolerance * 180 / Math.PI).toFixed(1)}` +
      ` deg)` + (missed.length ? `; not reached: frames ${missed.join(", ")}` : "");
    $("ik").dataset.reached = String(reached);
  }

  async function show(plan, download, blobUrl) {
    if (!plan.links.commands) return;
    const commands = JSON.parse(await (await download(plan.links.commands)).text());
    const d = commands.description;
    $("robot").hidden = false;
    $("robot-name").textContent = commands.robot;
    $("robot-caption").textContent = `${d.urdf_name} (${d.urdf}, ${d.package})` +
      (d.attachments.length ? ` with ${d.attachments.join("; ")}` : "") +
      `; base ${d.base_frame}, end effector ${d.end_effector_frame}; ${commands.points.length} points at ` +
      `${commands.control_hz} Hz; ${commands.collisions.colliding_points} colliding points, closest ` +
      `${(1000 * commands.collisions.min_distance).toFixed(0)} mm (${commands.collisions.closest.a} / ` +
      `${commands.collisions.closest.b})`;
    const c = commands.calibration;
    $("calibration").textContent = `${commands.calibration_source === "request" ? "from the request" :
      "the robot profile's default placement"}: p_R = M p_C0 + t\nM = ` +
      c.rotation.map((row) => row.map((v) => v.toFixed(3)).join(" ")).join("\n    ") +
      `\nt = ${c.translation.map((v) => v.toFixed(3)).join(" ")} m`;
    $("robot").dataset.joints = String(commands.joint_names.length);
    plots(commands);
    const replayName = "replay.mp4";
    if (plan.links[replayName]) {
      $("replay").src = blobUrl(await download(plan.links[replayName]));
      unsync = sync($("video"), $("replay"));
    }
  }

  window.lvpRobot = { show, reset };
})();
