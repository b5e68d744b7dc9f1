"""A custom-node pack for test servers only: text encoders of ComfyUI's own classes, built small.

ComfyUI's CLIPLoader and DualCLIPLoader build T5-XXL (4.8B parameters) and Qwen3-4B (4.0B) at full
size from configurations ComfyUI ships, whatever the file holds, which a 2-core test machine
cannot run. ``FlashTexTestTextEncoder`` loads the text-encoder files a test wrote through the same
``comfy.sd.load_clip`` those nodes call, with ``model_options`` shrinking each encoder's
configuration, so the tokenizers, the encoder classes and the conditioning they produce
(``pooled_output``, ``attention_mask``) are ComfyUI's own. A test swaps it in for a shipped
workflow's text-encoder loader node (the output, CLIP, is the same).
"""

import json

import comfy.sd
import folder_paths

TYPES = {"flux": comfy.sd.CLIPType.FLUX, "lumina2": comfy.sd.CLIPType.LUMINA2}


class FlashTexTestTextEncoder:
    @classmethod
    def INPUT_TYPES(cls):
        files = folder_paths.get_filename_list("text_encoders")
        return {
            "required": {
                "clip_name1": (files,),
                "clip_name2": (["none", *files],),
                "type": (list(TYPES),),
                "model_options": ("STRING", {"default": "{}"}),
            }
        }

    RETURN_TYPES = ("CLIP",)
    FUNCTION = "load"
    CATEGORY = "testing"

    def load(self, clip_name1, clip_name2, type, model_options):
        names = [clip_name1] + ([] if clip_name2 == "none" else [clip_name2])
        paths = [folder_paths.get_full_path_or_raise("text_encoders", n) for n in names]
        clip = comfy.sd.load_clip(
            ckpt_paths=paths,
            embedding_directory=folder_paths.get_folder_paths("embeddings"),
            clip_type=TYPES[type],
            model_options=json.loads(model_options),
        )
        return (clip,)


NODE_CLASS_MAPPINGS = {"FlashTexTestTextEncoder": FlashTexTestTextEncoder}
