# Contact laws (Ch. 2-3) and the packing solver (Ch. 1.2): curves of the report.
from pipeline.workflow import COMPAX


rule contact_figures:
    output:
        directory(f"{RESULTS}/contact"),
    log:
        f"{RESULTS}/logs/contact.log",
    params:
        args=lambda wc, output: ["contact-figures", "--out", output[0]],
    shell:
        COMPAX


rule packing_figures:
    output:
        directory(f"{RESULTS}/packing"),
    log:
        f"{RESULTS}/logs/packing.log",
    params:
        args=lambda wc, output: ["packing-figures", "--out", output[0]],
    shell:
        COMPAX
