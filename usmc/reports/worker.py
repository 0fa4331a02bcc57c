"""A second process that typesets a report while the command computes the run (two cores).

``usmc report`` and ``usmc synthesize --report`` spend about as long importing and driving the
plotting library as computing the run, and Python runs one of the two at a time.  The command
therefore starts this module as a process of its own first thing: it imports the report modules
(matplotlib) while the command verifies, synthesises and simulates, then receives the
:class:`~usmc.reports.data.ReportData` (plain data, pickled), renders the PDF and its appendix and
sends their bytes back.  The command writes the files itself, so what is written, when and
atomically is the same as in one process; so are the bytes (the same code renders them).

``USMC_REPORT_PROCESS=0`` renders in the command's own process.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys

#: Environment variable: ``0`` renders in the command's own process.
ENV = "USMC_REPORT_PROCESS"


class ReportProcess:
    """The report renderer in its own process, started at once (see the module docstring)."""

    def __init__(self):
        import atexit

        env = dict(os.environ, PYTHONWARNINGS="ignore")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmc.reports.worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        atexit.register(self.close)  # a command that ends early (bad input, exit 4, Ctrl-C) stops it

    def files(self, data, pdf_name: str) -> dict:
        """``{pdf_name: bytes, appendix name: text}`` of ``data`` (:func:`usmc.reports.pdf.files_of`)."""
        try:
            out, err = self.proc.communicate(pickle.dumps((data, pdf_name), protocol=pickle.HIGHEST_PROTOCOL))
        finally:
            self.close()
        if self.proc.returncode != 0:
            from usmc import interrupt

            interrupt.check()  # the same Ctrl-C stopped both processes: the command's interrupt
            last = err.decode(errors="replace").strip().splitlines()[-1:] or ["no message"]
            raise RuntimeError(f"the report process failed (exit {self.proc.returncode}): {last[0]}")
        return pickle.loads(out)

    def close(self) -> None:
        """Stop the process if it still runs (the command failed or was interrupted)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def start() -> ReportProcess | None:
    """A report process, or None when ``USMC_REPORT_PROCESS=0`` or it cannot be started."""
    if os.environ.get(ENV, "1") == "0":
        return None
    try:
        return ReportProcess()
    except OSError:
        return None


def report_files(process: ReportProcess | None, run, pdf_name: str) -> dict:
    """The files of a Run's report, rendered by ``process`` (or here when it is None)."""
    from usmc.reports.data import report_data

    data = report_data(run, pdf_name)
    if process is None:
        from usmc.reports.pdf import files_of

        return files_of(data, pdf_name)
    return process.files(data, pdf_name)


def main() -> None:
    """The process: import the renderer, read one job from stdin, write the files to stdout."""
    from usmc import interrupt
    from usmc.reports.pdf import files_of

    job = sys.stdin.buffer.read()
    if not job:  # the command ended before it had a report to render
        return
    data, pdf_name = pickle.loads(job)
    with interrupt.handling():
        files = files_of(data, pdf_name)
    sys.stdout.buffer.write(pickle.dumps(files, protocol=pickle.HIGHEST_PROTOCOL))
    sys.stdout.buffer.flush()


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        sys.exit(130)
