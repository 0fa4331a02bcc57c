"""The export command: build an exported controller for a target and report what it costs."""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import JSON_HELP, _emit_json, _progress, _user_errors, app

TARGETS = ("cortex-m4f",)


@app.command("export")
@_user_errors
def export_cmd(
    folder: str = typer.Argument(..., help="Folder of a single-precision export (usmc synthesize --precision single)."),
    target: str = typer.Option("cortex-m4f", "--target", help="Target to build for: cortex-m4f."),
    keep: Optional[str] = typer.Option(None, "--keep", help="Keep the objects and the linked image in this folder."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Build DIR/controller.c for a microcontroller and report its size, stack and linked helpers.

    cortex-m4f: arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2,
    warnings on any promotion to double as errors.  Reports text/data/bss of controller.o, the
    worst-case stack of usmc_step (-fstack-usage along GCC's call graph) and any double-precision
    helper (__aeabi_d*) or heap call the linked image holds; exits 4 when there is one.

    Example: usmc synthesize segbot-hw-figure8-sampled --precision single --out build/m4f &&
    usmc export build/m4f --target cortex-m4f
    """
    from usmc.errors import InputError
    from usmc.synth.export.cortex import build_cortex_m4f

    if target not in TARGETS:
        raise InputError(f"--target: is {target!r} (expected one of: {', '.join(TARGETS)})")
    with _progress(f"building {folder} for the {target}"):
        build = build_cortex_m4f(folder, keep)
    data = build.to_dict()
    if json_out:
        _emit_json(data)
    else:
        typer.echo(f"target {target}: {' '.join(build.flags)}")
        typer.echo(f"controller.o: text {build.text} B, data {build.data} B, bss {build.bss} B")
        typer.echo(f"worst-case stack of usmc_step: {build.stack} B ({' -> '.join(build.stack_path)})")
        typer.echo(f"C library calls: {', '.join(build.libm) or 'none'}")
        typer.echo(f"double-precision helpers linked: {', '.join(build.double_helpers) or 'none'}")
        typer.echo(f"heap calls linked: {', '.join(build.heap_calls) or 'none'}")
    if build.double_helpers or build.heap_calls:
        typer.echo("usmc: error: the build links double-precision helpers or heap calls", err=True)
        raise typer.Exit(4)
