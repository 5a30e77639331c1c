# Contact laws (Ch. 2-3) and the packing solver (Ch. 1.2): curves of the report.
from pipeline.workflow import compax


rule contact_figures:
    output:
        directory(f"{RESULTS}/contact"),
    log:
        f"{RESULTS}/logs/contact.log",
    run:
        compax(["contact-figures", "--out", output[0]], log[0])


rule packing_figures:
    output:
        directory(f"{RESULTS}/packing"),
    log:
        f"{RESULTS}/logs/packing.log",
    run:
        compax(["packing-figures", "--out", output[0]], log[0])
