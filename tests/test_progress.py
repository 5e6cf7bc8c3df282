"""Progress off a terminal (ndclf.progress): plain lines every 5% or every minute, never a
carriage return; a training run's stderr under capture holds exactly those lines."""

import io
from types import SimpleNamespace

from ndclf.progress import PlainProgress, progress_bar


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class TTY(io.StringIO):
    def isatty(self):
        return True


def test_a_line_every_five_percent_and_no_carriage_return():
    out, clock = io.StringIO(), FakeClock()
    bar = PlainProgress(total=6000, desc="run", unit="frame", file=out, clock=clock)
    for i in range(120):  # 6000 frames in batches of 50, 0.1 s each
        clock.t += 0.1
        bar.update(50)
        bar.set_postfix(ret=f"{-i:.1f}")
    bar.close()
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 20 == bar.lines
    assert lines[0].startswith("run: 300/6000 frame (5%), 500 frame/s, elapsed 0:01, eta 0:11")
    assert lines[-1].startswith("run: 6000/6000 frame (100%)") and lines[-1].endswith("ret=-118.0")  # set after the update before


def test_one_line_per_band_however_many_an_update_crosses_and_a_last_line_at_close():
    out = io.StringIO()
    bar = PlainProgress(total=1000, initial=100, file=out, clock=FakeClock())
    bar.update(500)  # 10% -> 60%: one line
    bar.update(10)   # still 61%: none
    bar.close()      # moved since the last line: one more
    bar.close()
    assert [line.split(",")[0] for line in out.getvalue().splitlines()] == [
        "600/1000 it (60%)", "610/1000 it (61%)"]


def test_lines_by_time_when_the_total_is_unknown():
    out, clock = io.StringIO(), FakeClock()
    bar = PlainProgress(total=None, unit="step", file=out, every_seconds=60, clock=clock)
    for _ in range(30):  # 300 s
        clock.t += 10
        bar.update(7)
    assert len(out.getvalue().splitlines()) == 5  # at 60, 120, 180, 240, 300 s
    assert out.getvalue().splitlines()[0].startswith("42 step, 0.7 step/s")


def test_progress_bar_picks_tqdm_on_a_terminal_only():
    assert isinstance(progress_bar(total=10, file=io.StringIO()), PlainProgress)
    bar = progress_bar(total=10, file=TTY())
    from tqdm import tqdm
    assert isinstance(bar, tqdm)
    bar.close()


def test_a_training_run_off_a_terminal_prints_plain_lines(tmp_path, capsys):
    from ndclf.rl.settings import RLSettings, SACSettings
    from ndclf.rl.envs import make_env_settings
    from ndclf.rl.run import prepare
    from ndclf.rl.train import train

    rl = RLSettings(algo="sac", shaping="none", frames=240, num_envs=4, eval_every=0,
                    eval_episodes=2, checkpoint_every=0, log_every=10,
                    log_dir=str(tmp_path / "runs"), progress=True, tb_images=False,
                    env={"max_steps": 40},
                    sac=SACSettings(hidden=[16], batch_size=16, buffer_size=500,
                                    frames_per_batch=40, init_random_frames=80))
    cfg = SimpleNamespace(experiment="test", system="dubins", checkpoint_path=tmp_path / "ck",
                          grid_dir=tmp_path / "grids", rl=rl,
                          env_settings=make_env_settings("dubins", rl.env))
    train(prepare(cfg, check_folder=False))
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [line for line in err.splitlines() if line.startswith("sac-none-seed0: ")]
    # 6 batches of 40 frames, each entering a new 5% band of 240: one line per batch
    assert [line.split(" (")[0] for line in lines] == [
        f"sac-none-seed0: {k}/240 frame" for k in range(40, 241, 40)]
